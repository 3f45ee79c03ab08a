//! The built-in stages, each in one module that declares its manifest kind (inputs, outputs,
//! settings) and its stage (name, output-format version, the pure function). To add a stage, write
//! such a module and list its kind in [`builtin`].

pub mod copy;
pub mod plant;
pub mod scene;
pub mod sdf;
pub mod trace;

use super::kind::{DynKind, KindImpl};

/// Every kind the manifest knows, in the order messages list them.
pub fn builtin() -> &'static [&'static dyn DynKind] {
    static KINDS: [&dyn DynKind; 5] = [
        &KindImpl::<sdf::SdfKind>::NEW,
        &KindImpl::<trace::PartKind>::NEW,
        &KindImpl::<plant::PlantKind>::NEW,
        &KindImpl::<copy::CopyKind>::NEW,
        &KindImpl::<scene::SceneKind>::NEW,
    ];
    &KINDS
}
