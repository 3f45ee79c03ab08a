//! Distance fields through their sidecars: the sidecar and the payload must agree, and every
//! value must be usable.

use std::path::Path;

use super::dds::{DdsLayout, DdsTexels, parse_dds};
use super::error::{LoadError, ensure, positive};
use super::resolver::{Resolver, folder_of};
use crate::format::sdf::{self as sdf_format, SdfPayload, SdfSidecar};
use crate::sim::terrain::DistanceField;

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
    load_field_in(&Resolver::new(folder_of(sidecar_path))?, sidecar_path)
}

/// [`load_field`] with the payload resolved under `resolver`'s root.
pub fn load_field_in(resolver: &Resolver, sidecar_path: &Path) -> Result<LoadedField, LoadError> {
    let sidecar: SdfSidecar =
        resolver.read_json(sidecar_path, sdf_format::SDF_SIDECAR_FORMAT, sdf_format::SDF_SIDECAR_VERSION)?;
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
    let texture = parse_dds(&payload_path, &resolver.read(&payload_path)?)?;
    let mismatch =
        |what, sidecar_value, found| LoadError::mismatch(sidecar_path, what, sidecar_value, &payload_path, found);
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
                    return Err(LoadError::out_of_range(
                        &payload_path,
                        format!(
                            "the distance at texel ({}, {}) of level {level}",
                            index % w as usize,
                            index / w as usize
                        ),
                        values[index].to_string(),
                        "a finite distance no larger than the level's width + height",
                    ));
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
    ensure(path, positive(sidecar.spread), "spread", sidecar.spread, "a positive number of texels")?;
    let size = format!("{}x{}", sidecar.width, sidecar.height);
    ensure(path, sidecar.width != 0 && sidecar.height != 0, "the size", size, "at least 1x1")?;
    let full = sdf_format::full_mip_count(sidecar.width, sidecar.height);
    let mips = sidecar.mip_count;
    ensure(path, mips != 0 && mips <= full, "mip_count", mips, "1 up to the full chain")?;
    let scale = &sidecar.scale;
    ensure(path, scale.iter().all(|s| *s > 0.0 && s.is_finite()), "scale", format!("{scale:?}"), "positive factors")?;
    let threshold = sidecar.threshold;
    ensure(path, (0.0..=1.0).contains(&threshold), "threshold", threshold, "a coverage from 0 to 1")?;
    let empty = sidecar.empty_mask_value;
    ensure(path, empty.is_finite(), "empty_mask_value", empty, "a finite distance")?;
    let hash = &sidecar.source_hash;
    ensure(path, hash.is_well_formed(), "source_hash", &hash.0, "blake3: and 64 lowercase hex digits")
}
