//! What to load beyond what the simulation needs.

/// What to load beyond what the simulation needs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LoadOptions {
    /// Also load the lossless float field a terrain names (the check measures A8 against it).
    pub float_terrain: bool,
    /// Also load the strip textures (the preview draws them; the check validates them).
    pub strip_textures: bool,
}

impl LoadOptions {
    /// Everything, as `sprig check` wants it.
    pub const ALL: LoadOptions = LoadOptions { float_terrain: true, strip_textures: true };
}
