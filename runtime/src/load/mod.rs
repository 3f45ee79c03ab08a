//! The one place the runtime reads files: JSON formats, DDS textures, distance fields, segment
//! lists, plants and scenes. Every error names the file and what is wrong with it. The loader
//! checks what it reads against the same rules the simulation's constructors apply (and against
//! the files it references), so whatever loads builds a world, and no step of it can fail.
//!
//! The parts: `error` (what went wrong, where), `json` (the formats and their version check),
//! `dds` (the texture reader), `resolver` (references kept inside the build folder), `field`
//! (distance fields through their sidecars), `plant` (segment lists and plant assemblies) and
//! `scene` (a scene with exactly the assets it uses).

mod dds;
mod error;
mod field;
mod json;
mod options;
mod plant;
mod resolver;
mod scene;

pub use dds::{DdsLayout, DdsTexels, DdsTexture, parse_dds, read_dds};
pub use error::LoadError;
pub use field::{LoadedField, load_field, load_field_in};
pub use json::{parse_json, read_bytes, read_json};
pub use options::LoadOptions;
pub use plant::{
    LoadedPart, LoadedPlant, load_plant, load_plant_under, load_segment_list, validate_plant, validate_segment_list,
};
pub use resolver::Resolver;
pub use scene::{LoadedScene, LoadedTerrain, load_scene};
