//! The one place the runtime reads files: JSON formats, DDS textures, distance fields, segment
//! lists, plants and scenes. Every error names the file and what is wrong with it; whatever loads
//! has been validated, so the simulation that follows cannot fail.

use std::collections::BTreeMap;
use std::path::{Component, Path, PathBuf};
use std::sync::Arc;

use ddsfile::{D3D10ResourceDimension, Dds, DxgiFormat, PixelFormatFlags};
use thiserror::Error;

use crate::format::plant::{self as plant_format, Plant, SegmentList};
use crate::format::scene::{self as scene_format, Scene};
use crate::format::sdf::{self as sdf_format, SdfPayload, SdfSidecar};
use crate::sim::terrain::DistanceField;

/// Why a build output could not be loaded.
#[derive(Debug, Error)]
pub enum LoadError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: not valid JSON for this format: {message}")]
    Json { path: PathBuf, message: String },
    #[error("{path}: format is {found:?}, expected {expected:?}")]
    WrongFormat { path: PathBuf, found: String, expected: &'static str },
    #[error(
        "{path}: format version {found} is not supported (this runtime reads version {supported}); rebuild the assets"
    )]
    WrongVersion { path: PathBuf, found: u32, supported: u32 },
    #[error("{path}: truncated: {what} needs {expected} bytes, the file has {found}")]
    Truncated { path: PathBuf, what: &'static str, expected: u64, found: u64 },
    #[error("{path}: not a DDS file this runtime reads: {message}")]
    Dds { path: PathBuf, message: String },
    #[error("{path}: the sidecar says {what} is {sidecar}, but {file} has {found}")]
    Mismatch { path: PathBuf, what: &'static str, sidecar: String, file: String, found: String },
    #[error("{path}: {what} is {value}, allowed: {allowed}")]
    OutOfRange { path: PathBuf, what: String, value: String, allowed: &'static str },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

impl LoadError {
    pub fn invalid(path: &Path, message: impl Into<String>) -> Self {
        Self::Invalid { path: path.to_path_buf(), message: message.into() }
    }

    /// The file the error is about.
    pub fn path(&self) -> &Path {
        match self {
            Self::Io { path, .. }
            | Self::Json { path, .. }
            | Self::WrongFormat { path, .. }
            | Self::WrongVersion { path, .. }
            | Self::Truncated { path, .. }
            | Self::Dds { path, .. }
            | Self::Mismatch { path, .. }
            | Self::OutOfRange { path, .. }
            | Self::Invalid { path, .. } => path,
        }
    }
}

/// Reads a whole file.
pub fn read_bytes(path: &Path) -> Result<Vec<u8>, LoadError> {
    std::fs::read(path).map_err(|source| LoadError::Io { path: path.to_path_buf(), source })
}

/// Reads and parses a JSON file, checking its `format` tag and version before the full parse so
/// that a file of another version gets a version error rather than a confusing field error.
pub fn read_json<T: serde::de::DeserializeOwned>(
    path: &Path,
    expected_format: &'static str,
    supported_version: u32,
) -> Result<T, LoadError> {
    let bytes = read_bytes(path)?;
    parse_json(path, &bytes, expected_format, supported_version)
}

/// [`read_json`] on bytes already in memory; `path` only names them in errors.
pub fn parse_json<T: serde::de::DeserializeOwned>(
    path: &Path,
    bytes: &[u8],
    expected_format: &'static str,
    supported_version: u32,
) -> Result<T, LoadError> {
    #[derive(serde::Deserialize)]
    struct Header {
        format: Option<String>,
        format_version: Option<u32>,
    }
    let header: Header = serde_json::from_slice(bytes)
        .map_err(|error| LoadError::Json { path: path.to_path_buf(), message: error.to_string() })?;
    let found = header.format.unwrap_or_default();
    if found != expected_format {
        return Err(LoadError::WrongFormat { path: path.to_path_buf(), found, expected: expected_format });
    }
    let version = header.format_version.unwrap_or(0);
    if version != supported_version {
        return Err(LoadError::WrongVersion { path: path.to_path_buf(), found: version, supported: supported_version });
    }
    serde_json::from_slice(bytes)
        .map_err(|error| LoadError::Json { path: path.to_path_buf(), message: error.to_string() })
}

// ------------------------------------------------------------------------------------------------
// DDS

/// The texel layouts the pipeline writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DdsLayout {
    /// Legacy header, `DDPF_ALPHA`, 8 bits.
    A8Legacy,
    /// DX10 header, `DXGI_FORMAT_A8_UNORM`.
    A8Dx10,
    /// DX10 header, `DXGI_FORMAT_R32_FLOAT`.
    R32FDx10,
    /// Legacy `A8B8G8R8` (bytes R, G, B, A) or DX10 `R8G8B8A8_UNORM[_SRGB]`.
    Rgba8,
    /// Legacy `A8R8G8B8` or DX10 `B8G8R8A8_UNORM[_SRGB]`; converted to RGBA on load.
    Bgra8,
}

impl DdsLayout {
    fn bytes_per_texel(self) -> u64 {
        match self {
            Self::A8Legacy | Self::A8Dx10 => 1,
            Self::R32FDx10 | Self::Rgba8 | Self::Bgra8 => 4,
        }
    }

    fn describe(self) -> &'static str {
        match self {
            Self::A8Legacy => "A8 (legacy header)",
            Self::A8Dx10 => "A8_UNORM (DX10 header)",
            Self::R32FDx10 => "R32_FLOAT (DX10 header)",
            Self::Rgba8 => "RGBA8",
            Self::Bgra8 => "BGRA8",
        }
    }
}

/// Texels of every mip level, level 0 first, each level top row first.
#[derive(Debug, Clone, PartialEq)]
pub enum DdsTexels {
    A8(Vec<u8>),
    R32F(Vec<f32>),
    /// Always in R, G, B, A byte order.
    Rgba8(Vec<u8>),
}

/// A 2D texture read from a DDS file.
#[derive(Debug, Clone, PartialEq)]
pub struct DdsTexture {
    pub layout: DdsLayout,
    pub width: u32,
    pub height: u32,
    pub mip_count: u32,
    pub texels: DdsTexels,
}

impl DdsTexture {
    /// Texel offset (in texels, not bytes) and size of `level`.
    pub fn level_range(&self, level: u32) -> (usize, u32, u32) {
        let mut offset = 0usize;
        for previous in 0..level {
            let (w, h) = sdf_format::level_size(self.width, self.height, previous);
            offset += w as usize * h as usize;
        }
        let (w, h) = sdf_format::level_size(self.width, self.height, level);
        (offset, w, h)
    }
}

const DDS_HEADER_BYTES: u64 = 128;
const DX10_HEADER_BYTES: u64 = 20;

/// Reads a 2D DDS texture in one of the layouts of [`DdsLayout`].
pub fn read_dds(path: &Path) -> Result<DdsTexture, LoadError> {
    let bytes = read_bytes(path)?;
    parse_dds(path, &bytes)
}

/// [`read_dds`] on bytes in memory; `path` only names them in errors.
pub fn parse_dds(path: &Path, bytes: &[u8]) -> Result<DdsTexture, LoadError> {
    let dds_error = |message: String| LoadError::Dds { path: path.to_path_buf(), message };
    let found = bytes.len() as u64;
    if found < 4 || &bytes[..4] != b"DDS " {
        return Err(dds_error("missing the \"DDS \" magic number".into()));
    }
    if found < DDS_HEADER_BYTES {
        return Err(LoadError::Truncated {
            path: path.to_path_buf(),
            what: "the DDS header",
            expected: DDS_HEADER_BYTES,
            found,
        });
    }
    let dx10 = bytes[80..84] == PixelFormatFlags::FOURCC.bits().to_le_bytes() && &bytes[84..88] == b"DX10";
    let header_bytes = DDS_HEADER_BYTES + if dx10 { DX10_HEADER_BYTES } else { 0 };
    if dx10 && found < header_bytes {
        return Err(LoadError::Truncated {
            path: path.to_path_buf(),
            what: "the DX10 header",
            expected: header_bytes,
            found,
        });
    }
    let dds = Dds::read(bytes).map_err(|error| dds_error(error.to_string()))?;
    let layout = classify(&dds).map_err(dds_error)?;
    if let Some(header10) = &dds.header10 {
        if header10.resource_dimension != D3D10ResourceDimension::Texture2D {
            return Err(dds_error(format!("resource dimension {:?}, expected Texture2D", header10.resource_dimension)));
        }
        if header10.array_size > 1 || !header10.misc_flag.is_empty() {
            return Err(dds_error("texture arrays and cube maps are not build outputs".into()));
        }
    }
    if !dds.header.caps2.is_empty() || dds.header.depth.is_some_and(|depth| depth > 1) {
        return Err(dds_error("cube maps and volume textures are not build outputs".into()));
    }
    let (width, height) = (dds.header.width, dds.header.height);
    if width == 0 || height == 0 {
        return Err(dds_error(format!("size {width}x{height}")));
    }
    let mip_count = dds.header.mip_map_count.unwrap_or(1).max(1);
    let full = sdf_format::full_mip_count(width, height);
    if mip_count > full {
        return Err(dds_error(format!("{mip_count} mip levels, but a {width}x{height} chain has at most {full}")));
    }
    let texel_count: u64 = (0..mip_count)
        .map(|level| {
            let (w, h) = sdf_format::level_size(width, height, level);
            u64::from(w) * u64::from(h)
        })
        .sum();
    let payload = texel_count * layout.bytes_per_texel();
    let expected = header_bytes + payload;
    if found < expected {
        return Err(LoadError::Truncated { path: path.to_path_buf(), what: "the texels", expected, found });
    }
    if found > expected {
        return Err(dds_error(format!(
            "{} bytes after the last mip level (expected {expected} in all)",
            found - expected
        )));
    }
    let data = &dds.data;
    let texels = match layout {
        DdsLayout::A8Legacy | DdsLayout::A8Dx10 => DdsTexels::A8(data.clone()),
        DdsLayout::R32FDx10 => DdsTexels::R32F(
            data.chunks_exact(4).map(|chunk| f32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]])).collect(),
        ),
        DdsLayout::Rgba8 => DdsTexels::Rgba8(data.clone()),
        DdsLayout::Bgra8 => {
            DdsTexels::Rgba8(data.chunks_exact(4).flat_map(|bgra| [bgra[2], bgra[1], bgra[0], bgra[3]]).collect())
        }
    };
    Ok(DdsTexture { layout, width, height, mip_count, texels })
}

/// Names the texel layout, refusing everything the pipeline does not write. In particular a
/// legacy 8-bit file flagged `DDPF_RGB | DDPF_ALPHAPIXELS` (what `ddsfile`'s writer emits for A8) is
/// refused: DirectX's loaders reject it.
fn classify(dds: &Dds) -> Result<DdsLayout, String> {
    if let Some(header10) = &dds.header10 {
        return match header10.dxgi_format {
            DxgiFormat::A8_UNorm => Ok(DdsLayout::A8Dx10),
            DxgiFormat::R32_Float => Ok(DdsLayout::R32FDx10),
            DxgiFormat::R8G8B8A8_UNorm | DxgiFormat::R8G8B8A8_UNorm_sRGB => Ok(DdsLayout::Rgba8),
            DxgiFormat::B8G8R8A8_UNorm | DxgiFormat::B8G8R8A8_UNorm_sRGB => Ok(DdsLayout::Bgra8),
            other => Err(format!("DXGI format {other:?} is not one the pipeline writes")),
        };
    }
    let format = &dds.header.spf;
    let flags = format.flags;
    if flags.contains(PixelFormatFlags::FOURCC) {
        return Err(format!("compressed format {:?} is not one the pipeline writes", format.fourcc));
    }
    if flags == PixelFormatFlags::ALPHA {
        return match (format.rgb_bit_count, format.a_bit_mask) {
            // DDPF_ALPHA files keep the bit count in the RGB field, which `ddsfile` only reads
            // with DDPF_RGB; a mask of 0xFF is what identifies 8 bits here.
            (_, Some(0xFF)) => Ok(DdsLayout::A8Legacy),
            (_, mask) => Err(format!("alpha-only texture with mask {mask:?}, expected 0xFF")),
        };
    }
    if flags == PixelFormatFlags::RGB | PixelFormatFlags::ALPHA_PIXELS {
        let masks = (format.rgb_bit_count, format.r_bit_mask, format.g_bit_mask, format.b_bit_mask, format.a_bit_mask);
        return match masks {
            (Some(32), Some(0xFF), Some(0xFF00), Some(0xFF_0000), Some(0xFF00_0000)) => Ok(DdsLayout::Rgba8),
            (Some(32), Some(0xFF_0000), Some(0xFF00), Some(0xFF), Some(0xFF00_0000)) => Ok(DdsLayout::Bgra8),
            (Some(8), Some(0), Some(0), Some(0), Some(0xFF)) => {
                Err("8-bit alpha flagged DDPF_RGB | DDPF_ALPHAPIXELS; an A8 file must be flagged DDPF_ALPHA only"
                    .into())
            }
            other => Err(format!("uncompressed layout {other:?} is not one the pipeline writes")),
        };
    }
    Err(format!("pixel format flags {:#x} are not ones the pipeline writes", flags.bits()))
}

// ------------------------------------------------------------------------------------------------
// Distance fields

/// A distance field with every mip level the file holds, each in its own level's texels.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedField {
    pub sidecar: SdfSidecar,
    /// Level 0 first.
    pub levels: Vec<DistanceField>,
}

/// Loads a distance field through its sidecar (`terrain.dds.json`), checking that the sidecar and
/// the payload agree and that every value is usable.
pub fn load_field(sidecar_path: &Path) -> Result<LoadedField, LoadError> {
    let folder = sidecar_path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    load_field_in(&Resolver::new(folder)?, sidecar_path)
}

/// [`load_field`] with the payload resolved under `resolver`'s root.
pub fn load_field_in(resolver: &Resolver, sidecar_path: &Path) -> Result<LoadedField, LoadError> {
    let sidecar: SdfSidecar = read_json(sidecar_path, sdf_format::SDF_SIDECAR_FORMAT, sdf_format::SDF_SIDECAR_VERSION)?;
    validate_sidecar(sidecar_path, &sidecar)?;
    let expected_layout = match sidecar.payload {
        SdfPayload::DdsA8 => DdsLayout::A8Legacy,
        SdfPayload::DdsA8Dx10 => DdsLayout::A8Dx10,
        SdfPayload::DdsR32F => DdsLayout::R32FDx10,
        other => {
            return Err(LoadError::invalid(
                sidecar_path,
                format!(
                    "payload {other:?} is not a runtime format; the runtime reads DDS fields (dds-a8, dds-a8-dx10, dds-r32f)"
                ),
            ));
        }
    };
    let payload_path = resolver.resolve(sidecar_path, &sidecar.file)?;
    let texture = read_dds(&payload_path)?;
    let mismatch = |what: &'static str, sidecar_value: String, found: String| LoadError::Mismatch {
        path: sidecar_path.to_path_buf(),
        what,
        sidecar: sidecar_value,
        file: payload_path.display().to_string(),
        found,
    };
    if texture.layout != expected_layout {
        return Err(mismatch("the texel layout", expected_layout.describe().into(), texture.layout.describe().into()));
    }
    if (texture.width, texture.height) != (sidecar.width, sidecar.height) {
        return Err(mismatch(
            "the size",
            format!("{}x{}", sidecar.width, sidecar.height),
            format!("{}x{}", texture.width, texture.height),
        ));
    }
    if texture.mip_count != sidecar.mip_count {
        return Err(mismatch("the mip count", sidecar.mip_count.to_string(), texture.mip_count.to_string()));
    }
    let mut levels = Vec::with_capacity(texture.mip_count as usize);
    for level in 0..texture.mip_count {
        let (offset, w, h) = texture.level_range(level);
        let count = w as usize * h as usize;
        let spread = sdf_format::level_spread(sidecar.spread, level);
        let field = match &texture.texels {
            DdsTexels::A8(bytes) => DistanceField::from_a8(w, h, &bytes[offset..offset + count], spread),
            DdsTexels::R32F(values) => {
                let values = &values[offset..offset + count];
                // No distance in a w x h level can exceed w + h: the empty mask stores -(w + h).
                let bound = (w + h) as f32 + 1.0;
                if let Some(index) = values.iter().position(|v| v.is_nan() || v.abs() > bound) {
                    return Err(LoadError::OutOfRange {
                        path: payload_path.clone(),
                        what: format!(
                            "the distance at texel ({}, {}) of level {level}",
                            index % w as usize,
                            index / w as usize
                        ),
                        value: values[index].to_string(),
                        allowed: "a finite distance no larger than the level's width + height",
                    });
                }
                DistanceField::from_distances(w, h, values.to_vec())
            }
            DdsTexels::Rgba8(_) => None,
        };
        levels.push(field.ok_or_else(|| LoadError::invalid(&payload_path, format!("level {level} is empty")))?);
    }
    Ok(LoadedField { sidecar, levels })
}

fn validate_sidecar(path: &Path, sidecar: &SdfSidecar) -> Result<(), LoadError> {
    let out_of_range = |what: &str, value: String, allowed: &'static str| LoadError::OutOfRange {
        path: path.to_path_buf(),
        what: what.to_string(),
        value,
        allowed,
    };
    if !(sidecar.spread > 0.0 && sidecar.spread.is_finite()) {
        return Err(out_of_range("spread", sidecar.spread.to_string(), "a positive number of texels"));
    }
    if sidecar.width == 0 || sidecar.height == 0 {
        return Err(out_of_range("the size", format!("{}x{}", sidecar.width, sidecar.height), "at least 1x1"));
    }
    let full = sdf_format::full_mip_count(sidecar.width, sidecar.height);
    if sidecar.mip_count == 0 || sidecar.mip_count > full {
        return Err(out_of_range("mip_count", sidecar.mip_count.to_string(), "1 up to the full chain"));
    }
    if !sidecar.scale.iter().all(|s| *s > 0.0 && s.is_finite()) {
        return Err(out_of_range("scale", format!("{:?}", sidecar.scale), "positive factors"));
    }
    if !(0.0..=1.0).contains(&sidecar.threshold) {
        return Err(out_of_range("threshold", sidecar.threshold.to_string(), "a coverage from 0 to 1"));
    }
    if !sidecar.empty_mask_value.is_finite() {
        return Err(out_of_range("empty_mask_value", sidecar.empty_mask_value.to_string(), "a finite distance"));
    }
    if !sidecar.source_hash.is_well_formed() {
        return Err(out_of_range("source_hash", sidecar.source_hash.0.clone(), "blake3: and 64 lowercase hex digits"));
    }
    Ok(())
}

/// Resolves references between build outputs. A reference is a relative path from the folder of
/// the file that holds it; it may use `..` but must stay inside the root (the build folder), so
/// that a scene can never make the runtime read outside what the pipeline wrote.
#[derive(Debug, Clone)]
pub struct Resolver {
    root: PathBuf,
}

impl Resolver {
    /// A resolver for files below `root`. The root is made absolute so that every resolved path
    /// can be compared with it lexically.
    pub fn new(root: &Path) -> Result<Self, LoadError> {
        let root = std::path::absolute(root).map_err(|source| LoadError::Io { path: root.to_path_buf(), source })?;
        Ok(Self { root: normalise(&root) })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    /// `reference` relative to the folder of `from`.
    pub fn resolve(&self, from: &Path, reference: &str) -> Result<PathBuf, LoadError> {
        let relative = Path::new(reference);
        if reference.is_empty() || relative.components().any(|c| matches!(c, Component::RootDir | Component::Prefix(_)))
        {
            return Err(LoadError::invalid(from, format!("{reference:?} must be a relative path")));
        }
        let folder = from.parent().unwrap_or(Path::new(""));
        let joined = std::path::absolute(folder.join(relative))
            .map_err(|source| LoadError::Io { path: from.to_path_buf(), source })?;
        let resolved = normalise(&joined);
        if !resolved.starts_with(&self.root) {
            return Err(LoadError::invalid(
                from,
                format!("{reference:?} leaves the build folder {}", self.root.display()),
            ));
        }
        Ok(resolved)
    }
}

/// Removes `.` and resolves `..` lexically (a `..` at the root stays at the root).
fn normalise(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for component in path.components() {
        match component {
            Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out
}

// ------------------------------------------------------------------------------------------------
// Segment lists and plants

/// Checks every parameter a simulation depends on. Values that would make it divide by zero or
/// blow up are refused here, so they are never simulated (digest §3.3; the extreme-case
/// catalogue's "bad parameters" gate). `path` names the file in the error.
pub fn validate_segment_list(path: &Path, list: &SegmentList) -> Result<(), LoadError> {
    let out_of_range = |what: String, value: String, allowed: &'static str| LoadError::OutOfRange {
        path: path.to_path_buf(),
        what,
        value,
        allowed,
    };
    if list.branches.is_empty() {
        return Err(LoadError::invalid(path, "no branches"));
    }
    let strip = &list.strip;
    for (branch_index, branch) in list.branches.iter().enumerate() {
        let name = |field: &str| format!("branch {branch_index} ({:?}) {field}", branch.name);
        if branch.segments.is_empty() {
            return Err(LoadError::invalid(path, format!("branch {branch_index} ({:?}) has no segments", branch.name)));
        }
        match (branch.parent, branch.parent_segment) {
            (None, None) => {}
            (Some(parent), Some(segment)) => {
                if parent as usize >= branch_index {
                    return Err(out_of_range(name("parent"), parent.to_string(), "an earlier branch"));
                }
                let parent_segments = list.branches[parent as usize].segments.len();
                if segment as usize >= parent_segments {
                    return Err(out_of_range(name("parent_segment"), segment.to_string(), "a segment of the parent"));
                }
            }
            _ => {
                return Err(LoadError::invalid(path, format!("{} and parent_segment go together", name("parent"))));
            }
        }
        let [x, y, w, h] = branch.strip_rect;
        if u64::from(x) + u64::from(w) > u64::from(strip.width) || u64::from(y) + u64::from(h) > u64::from(strip.height)
        {
            return Err(out_of_range(name("strip_rect"), format!("{:?}", branch.strip_rect), "inside the strip"));
        }
        for (segment_index, segment) in branch.segments.iter().enumerate() {
            let field =
                |field: &str| format!("branch {branch_index} ({:?}) segment {segment_index} {field}", branch.name);
            let finite = [
                ("start.x", segment.start[0]),
                ("start.y", segment.start[1]),
                ("angle", segment.angle),
                ("relative_angle", segment.relative_angle),
                ("s_range[0]", segment.s_range[0]),
                ("s_range[1]", segment.s_range[1]),
                ("u_range[0]", segment.u_range[0]),
                ("u_range[1]", segment.u_range[1]),
                ("rest_curvature", segment.rest_curvature),
            ];
            for (label, value) in finite {
                if !value.is_finite() {
                    return Err(out_of_range(field(label), value.to_string(), "a finite number"));
                }
            }
            let non_negative = [
                ("length", segment.length),
                ("thickness_start", segment.thickness_start),
                ("thickness_end", segment.thickness_end),
                ("stiffness", segment.stiffness),
                ("damping", segment.damping),
                ("growth_start", segment.growth_start),
            ];
            for (label, value) in non_negative {
                if !(value >= 0.0 && value.is_finite()) {
                    return Err(out_of_range(field(label), value.to_string(), "a finite number >= 0"));
                }
            }
            if !(segment.mass > 0.0 && segment.mass.is_finite()) {
                return Err(out_of_range(field("mass"), segment.mass.to_string(), "a finite number > 0"));
            }
            if !(segment.growth_tau > 0.0 && segment.growth_tau.is_finite()) {
                return Err(out_of_range(field("growth_tau"), segment.growth_tau.to_string(), "a finite time > 0"));
            }
        }
    }
    Ok(())
}

/// One part of a plant: its segment list and, when asked for, its strip texture.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedPart {
    pub path: PathBuf,
    pub segments: SegmentList,
    pub strip: Option<DdsTexture>,
}

/// A plant assembly with every part it uses.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedPlant {
    pub path: PathBuf,
    pub plant: Plant,
    pub parts: Vec<LoadedPart>,
}

/// Loads and validates a segment list.
pub fn load_segment_list(path: &Path) -> Result<SegmentList, LoadError> {
    let list: SegmentList = read_json(path, plant_format::SEGMENT_LIST_FORMAT, plant_format::SEGMENT_LIST_VERSION)?;
    validate_segment_list(path, &list)?;
    Ok(list)
}

/// Checks a plant assembly against its parts.
pub fn validate_plant(path: &Path, plant: &Plant, parts: &[SegmentList]) -> Result<(), LoadError> {
    let out_of_range = |what: String, value: String, allowed: &'static str| LoadError::OutOfRange {
        path: path.to_path_buf(),
        what,
        value,
        allowed,
    };
    if plant.parts.is_empty() {
        return Err(LoadError::invalid(path, "no parts"));
    }
    for (index, part) in plant.parts.iter().enumerate() {
        if !(part.scale > 0.0 && part.scale.is_finite()) {
            return Err(out_of_range(format!("part {index} scale"), part.scale.to_string(), "a finite number > 0"));
        }
        let preset = &part.preset;
        for (name, value) in [
            ("mass_scale", preset.mass_scale),
            ("stiffness_scale", preset.stiffness_scale),
            ("damping_scale", preset.damping_scale),
        ] {
            if !(value > 0.0 && value.is_finite()) {
                return Err(out_of_range(
                    format!("part {index} preset.{name}"),
                    value.to_string(),
                    "a finite number > 0",
                ));
            }
        }
        match (&part.attach, index) {
            (None, 0) => {}
            (None, _) => {
                return Err(LoadError::invalid(
                    path,
                    format!("part {index} has no attachment; only part 0 is the root"),
                ));
            }
            (Some(_), 0) => return Err(LoadError::invalid(path, "part 0 is the root and cannot be attached")),
            (Some(attach), _) => {
                if attach.part as usize >= index {
                    return Err(out_of_range(
                        format!("part {index} attach.part"),
                        attach.part.to_string(),
                        "an earlier part",
                    ));
                }
                let parent = &parts[attach.part as usize];
                let Some(branch) = parent.branches.get(attach.branch as usize) else {
                    return Err(out_of_range(
                        format!("part {index} attach.branch"),
                        attach.branch.to_string(),
                        "a branch of that part",
                    ));
                };
                if attach.segment as usize >= branch.segments.len() {
                    return Err(out_of_range(
                        format!("part {index} attach.segment"),
                        attach.segment.to_string(),
                        "a segment of that branch",
                    ));
                }
                if !(0.0..=1.0).contains(&attach.at) {
                    return Err(out_of_range(format!("part {index} attach.at"), attach.at.to_string(), "0 to 1"));
                }
                if !attach.angle.is_finite() {
                    return Err(out_of_range(
                        format!("part {index} attach.angle"),
                        attach.angle.to_string(),
                        "a finite angle",
                    ));
                }
            }
        }
    }
    Ok(())
}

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

/// A scene's terrain and its fields.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedTerrain {
    pub reference: scene_format::TerrainRef,
    /// The A8 field the runtime collides against.
    pub field: LoadedField,
    /// The float field, when the scene names one and it was asked for.
    pub float_field: Option<LoadedField>,
}

/// A scene with exactly the assets it uses, each loaded once.
#[derive(Debug, Clone)]
pub struct LoadedScene {
    pub path: PathBuf,
    pub scene: Scene,
    pub terrain: Option<LoadedTerrain>,
    /// One entry per distinct plant file, in order of first use.
    pub plants: Vec<Arc<LoadedPlant>>,
    /// For each of `scene.plants`, its index in `plants`.
    pub instance_plants: Vec<usize>,
    /// Every file read, in the order read.
    pub files_read: Vec<PathBuf>,
}

/// Loads a scene and only what it references. Every reference must stay below `root` (the build
/// folder); `None` means the scene's own folder.
pub fn load_scene(path: &Path, root: Option<&Path>, options: LoadOptions) -> Result<LoadedScene, LoadError> {
    let scene_folder = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let resolver = Resolver::new(root.unwrap_or(scene_folder))?;
    let path = &std::path::absolute(path).map_err(|source| LoadError::Io { path: path.to_path_buf(), source })?;
    let mut files_read = vec![path.to_path_buf()];
    let scene: Scene = read_json(path, scene_format::SCENE_FORMAT, scene_format::SCENE_VERSION)?;
    validate_scene(path, &scene)?;
    let terrain = match &scene.terrain {
        None => None,
        Some(reference) => {
            let field_path = resolver.resolve(path, &reference.field)?;
            let field = load_field_in(&resolver, &field_path)?;
            files_read.extend([field_path.clone(), resolver.resolve(&field_path, &field.sidecar.file)?]);
            if !field.sidecar.payload.is_quantised() {
                return Err(LoadError::invalid(
                    &field_path,
                    "terrain.field must be an A8 field (dds-a8 or dds-a8-dx10); name the R32F one as float_field",
                ));
            }
            let float_field = match (&reference.float_field, options.float_terrain) {
                (Some(float_reference), true) => {
                    let float_path = resolver.resolve(path, float_reference)?;
                    let float = load_field_in(&resolver, &float_path)?;
                    files_read.extend([float_path.clone(), resolver.resolve(&float_path, &float.sidecar.file)?]);
                    if float.sidecar.payload != SdfPayload::DdsR32F {
                        return Err(LoadError::invalid(
                            &float_path,
                            "terrain.float_field must be an R32F field (dds-r32f)",
                        ));
                    }
                    if (float.sidecar.width, float.sidecar.height) != (field.sidecar.width, field.sidecar.height) {
                        return Err(LoadError::Mismatch {
                            path: field_path.clone(),
                            what: "the terrain size",
                            sidecar: format!("{}x{}", field.sidecar.width, field.sidecar.height),
                            file: float_path.display().to_string(),
                            found: format!("{}x{}", float.sidecar.width, float.sidecar.height),
                        });
                    }
                    Some(float)
                }
                _ => None,
            };
            Some(LoadedTerrain { reference: reference.clone(), field, float_field })
        }
    };
    let mut plants: Vec<Arc<LoadedPlant>> = Vec::new();
    let mut by_path: BTreeMap<PathBuf, usize> = BTreeMap::new();
    let mut instance_plants = Vec::with_capacity(scene.plants.len());
    for instance in &scene.plants {
        let plant_path = resolver.resolve(path, &instance.plant)?;
        let index = match by_path.get(&plant_path) {
            Some(&index) => index,
            None => {
                let plant = load_plant_in(&resolver, &plant_path, options, &mut files_read)?;
                plants.push(Arc::new(plant));
                by_path.insert(plant_path, plants.len() - 1);
                plants.len() - 1
            }
        };
        instance_plants.push(index);
    }
    // Silk attachments name plant segments: checked now that the plants are known.
    let segment_counts: Vec<usize> = instance_plants
        .iter()
        .map(|&index| {
            plants[index]
                .parts
                .iter()
                .flat_map(|part| &part.segments.branches)
                .map(|branch| branch.segments.len())
                .sum()
        })
        .collect();
    crate::sim::effects::validate(&scene, Some(&segment_counts))
        .map_err(|message| LoadError::invalid(path, message))?;
    Ok(LoadedScene { path: path.to_path_buf(), scene, terrain, plants, instance_plants, files_read })
}

/// Loads a plant assembly and its parts; references stay below the plant's folder.
pub fn load_plant(path: &Path, options: LoadOptions) -> Result<LoadedPlant, LoadError> {
    let folder = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let path = &std::path::absolute(path).map_err(|source| LoadError::Io { path: path.to_path_buf(), source })?;
    load_plant_in(&Resolver::new(folder)?, path, options, &mut Vec::new())
}

fn load_plant_in(
    resolver: &Resolver,
    path: &Path,
    options: LoadOptions,
    files_read: &mut Vec<PathBuf>,
) -> Result<LoadedPlant, LoadError> {
    files_read.push(path.to_path_buf());
    let plant: Plant = read_json(path, plant_format::PLANT_FORMAT, plant_format::PLANT_VERSION)?;
    let mut parts = Vec::with_capacity(plant.parts.len());
    for part in &plant.parts {
        let part_path = resolver.resolve(path, &part.segments)?;
        files_read.push(part_path.clone());
        let segments = load_segment_list(&part_path)?;
        let strip = if options.strip_textures {
            let strip_path = resolver.resolve(&part_path, &segments.strip.file)?;
            files_read.push(strip_path.clone());
            let texture = read_dds(&strip_path)?;
            if !matches!(texture.layout, DdsLayout::Rgba8 | DdsLayout::Bgra8) {
                return Err(LoadError::Mismatch {
                    path: part_path.clone(),
                    what: "the strip layout",
                    sidecar: "RGBA8".into(),
                    file: strip_path.display().to_string(),
                    found: texture.layout.describe().into(),
                });
            }
            if (texture.width, texture.height) != (segments.strip.width, segments.strip.height) {
                return Err(LoadError::Mismatch {
                    path: part_path.clone(),
                    what: "the strip size",
                    sidecar: format!("{}x{}", segments.strip.width, segments.strip.height),
                    file: strip_path.display().to_string(),
                    found: format!("{}x{}", texture.width, texture.height),
                });
            }
            Some(texture)
        } else {
            None
        };
        parts.push(LoadedPart { path: part_path, segments, strip });
    }
    let lists: Vec<SegmentList> = parts.iter().map(|part| part.segments.clone()).collect();
    validate_plant(path, &plant, &lists)?;
    Ok(LoadedPlant { path: path.to_path_buf(), plant, parts })
}

fn validate_scene(path: &Path, scene: &Scene) -> Result<(), LoadError> {
    let out_of_range = |what: String, value: String, allowed: &'static str| LoadError::OutOfRange {
        path: path.to_path_buf(),
        what,
        value,
        allowed,
    };
    if !scene.gravity.iter().all(|g| g.is_finite()) {
        return Err(out_of_range("gravity".into(), format!("{:?}", scene.gravity), "finite"));
    }
    if let Some(wind) = &scene.wind {
        if !wind.velocity.iter().all(|v| v.is_finite()) {
            return Err(out_of_range("wind.velocity".into(), format!("{:?}", wind.velocity), "finite"));
        }
        if !(wind.gust >= 0.0 && wind.gust.is_finite()) {
            return Err(out_of_range("wind.gust".into(), wind.gust.to_string(), "a finite fraction >= 0"));
        }
        if !(wind.gust_period > 0.0 && wind.gust_period.is_finite()) {
            return Err(out_of_range("wind.gust_period".into(), wind.gust_period.to_string(), "a finite time > 0"));
        }
        if !(wind.drag >= 0.0 && wind.drag.is_finite()) {
            return Err(out_of_range("wind.drag".into(), wind.drag.to_string(), "a finite rate >= 0 per second"));
        }
    }
    if let Some(terrain) = &scene.terrain {
        if !(terrain.texel_size > 0.0 && terrain.texel_size.is_finite()) {
            return Err(out_of_range(
                "terrain.texel_size".into(),
                terrain.texel_size.to_string(),
                "a finite number > 0",
            ));
        }
        if !terrain.origin.iter().all(|v| v.is_finite()) {
            return Err(out_of_range("terrain.origin".into(), format!("{:?}", terrain.origin), "finite"));
        }
    }
    for (index, instance) in scene.plants.iter().enumerate() {
        if !instance.position.iter().all(|v| v.is_finite()) {
            return Err(out_of_range(
                format!("plants[{index}].position"),
                format!("{:?}", instance.position),
                "finite",
            ));
        }
        if !(instance.scale > 0.0 && instance.scale.is_finite()) {
            return Err(out_of_range(
                format!("plants[{index}].scale"),
                instance.scale.to_string(),
                "a finite number > 0",
            ));
        }
        if !(instance.planted_at >= 0.0 && instance.planted_at.is_finite()) {
            return Err(out_of_range(
                format!("plants[{index}].planted_at"),
                instance.planted_at.to_string(),
                "a finite time >= 0",
            ));
        }
    }
    Ok(())
}
