//! Plant assembly (docs/techniques.md §4.1: what the game did by script, here declarative data):
//! which part hangs from which segment of which parent branch, at what angle, with what preset,
//! turned into the runtime's [`Plant`] format. Pure: descriptions and segment lists in, a plant
//! out.
//!
//! The description (TOML or JSON; unknown keys are errors):
//!
//! ```toml
//! name = "fern"
//! [[parts]]
//! name = "trunk"                 # a traced part: its segment list
//! [[parts]]
//! name = "frond-1"
//! part = "frond"                 # the traced part, when one is used several times
//! scale = 0.8
//! attach = { part = "trunk", branch = "main", at_s = 140.0, angle_degrees = -35.0 }
//! preset = { preset = "floppy", stiffness_scale = 0.5 }
//! ```
//!
//! `attach.branch` defaults to the parent part's first (root) branch; the attachment point is
//! `at_s` pixels of arc length along that branch, or `segment` and `at` (0 at the segment's start,
//! 1 at its end). `angle_degrees` is the child's first segment relative to that parent segment,
//! positive towards +angle (clockwise on screen, y down). Exactly one part has no `attach`: the
//! root, planted at the plant's origin. Per-part presets scale mass, stiffness and damping; a
//! named preset scales stiffness (stiff 4, normal 1, floppy 1/4) and damping with its square
//! root, so the damping ratio is kept, then the explicit scales multiply in.

use serde::{Deserialize, Serialize};
use sprig_runtime::format::plant::{self as format, Attachment, PartPreset, Plant, PlantPart, SegmentList};

use super::segments::PresetName;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantDescription {
    pub name: String,
    pub parts: Vec<PartDescription>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartDescription {
    /// This part instance's name (what `attach.part` refers to); also the traced part's name
    /// unless `part` says otherwise.
    pub name: String,
    /// The traced part this instance uses, when one part appears several times.
    #[serde(default)]
    pub part: Option<String>,
    #[serde(default = "one")]
    pub scale: f64,
    #[serde(default)]
    pub attach: Option<AttachDescription>,
    #[serde(default)]
    pub preset: Option<PartPresetDescription>,
}

fn one() -> f64 {
    1.0
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttachDescription {
    /// The parent part's name.
    pub part: String,
    /// The parent branch's name [default: the parent part's first branch].
    #[serde(default)]
    pub branch: Option<String>,
    /// Arc length along the parent branch, pixels of the parent part.
    #[serde(default)]
    pub at_s: Option<f64>,
    /// Or: a segment index and a position along it in [0, 1].
    #[serde(default)]
    pub segment: Option<u32>,
    #[serde(default)]
    pub at: Option<f64>,
    /// Angle of the child's first segment relative to the parent segment, degrees.
    #[serde(default)]
    pub angle_degrees: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct PartPresetDescription {
    #[serde(default)]
    pub preset: Option<PresetName>,
    #[serde(default)]
    pub mass_scale: Option<f64>,
    #[serde(default)]
    pub stiffness_scale: Option<f64>,
    #[serde(default)]
    pub damping_scale: Option<f64>,
}

/// One traced part as the assembly sees it.
#[derive(Debug, Clone, Copy)]
pub struct PartRef<'a> {
    pub name: &'a str,
    /// Its segment list file, relative to the plant file's folder.
    pub segments_file: &'a str,
    pub segments: &'a SegmentList,
}

impl PartDescription {
    /// The traced part this instance uses.
    pub fn traced_part(&self) -> &str {
        self.part.as_deref().unwrap_or(&self.name)
    }
}

impl PlantDescription {
    /// Parses TOML (or JSON when the text starts with `{`); `file` names it in messages.
    pub fn parse(text: &str, file: &str) -> Result<Self, String> {
        let description: Self = if text.trim_start().starts_with('{') {
            serde_json::from_str(text).map_err(|error| format!("{file}: {error}"))?
        } else {
            toml::from_str(text).map_err(|error| format!("{file}: {error}"))?
        };
        Ok(description)
    }

    /// The index of the part named `name`.
    fn index_of(&self, name: &str) -> Option<usize> {
        self.parts.iter().position(|p| p.name == name)
    }

    /// Names of the traced parts this plant needs, sorted, without repeats.
    pub fn part_names(&self) -> Vec<&str> {
        let mut names: Vec<&str> = self.parts.iter().map(PartDescription::traced_part).collect();
        names.sort_unstable();
        names.dedup();
        names
    }
}

/// Assembles a plant; every problem names the file, the part and what is wrong.
pub fn assemble_plant(description: &PlantDescription, parts: &[PartRef], file: &str) -> Result<Plant, String> {
    check_parts(description, parts, file)?;
    let order = parents_first(description, file)?;
    let mut out = Vec::with_capacity(order.len());
    for &index in &order {
        let part = &description.parts[index];
        let reference = traced_part(parts, part.traced_part(), file)?;
        let attach = match &part.attach {
            None => None,
            Some(attach) => Some(attachment(description, parts, &order, part, attach, file)?),
        };
        out.push(PlantPart {
            segments: reference.segments_file.to_string(),
            attach,
            scale: part.scale as f32,
            preset: part_preset(part.preset.as_ref()).map_err(|problem| part_error(file, part, problem))?,
        });
    }
    Ok(Plant {
        format: format::PLANT_FORMAT.into(),
        format_version: format::PLANT_VERSION,
        name: description.name.clone(),
        parts: out,
    })
}

/// A problem with one part of the description.
fn part_error(file: &str, part: &PartDescription, problem: impl std::fmt::Display) -> String {
    format!("{file}: part {:?}: {problem}", part.name)
}

/// The traced part `name`'s segment list.
fn traced_part<'p, 'a>(parts: &'p [PartRef<'a>], name: &str, file: &str) -> Result<&'p PartRef<'a>, String> {
    parts.iter().find(|p| p.name == name).ok_or_else(|| format!("{file}: part {name:?} missing"))
}

/// Every part once, with a positive scale and a traced segment list, and exactly one root.
fn check_parts(description: &PlantDescription, parts: &[PartRef], file: &str) -> Result<(), String> {
    if description.parts.is_empty() {
        return Err(format!("{file}: the plant has no parts"));
    }
    let mut seen = std::collections::BTreeSet::new();
    for part in &description.parts {
        if !seen.insert(part.name.as_str()) {
            return Err(format!("{file}: part {:?} is listed twice", part.name));
        }
        if !(part.scale.is_finite() && part.scale > 0.0) {
            return Err(part_error(file, part, format!("scale {} must be a positive number", part.scale)));
        }
        if !parts.iter().any(|p| p.name == part.traced_part()) {
            return Err(format!("{file}: part {:?} has no traced segment list", part.traced_part()));
        }
    }
    let roots: Vec<&str> = description.parts.iter().filter(|p| p.attach.is_none()).map(|p| p.name.as_str()).collect();
    if roots.len() != 1 {
        return Err(format!(
            "{file}: exactly one part must have no \"attach\" (the root); found {}: {:?}",
            roots.len(),
            roots
        ));
    }
    Ok(())
}

/// The parts' indices, parents first (so the root is at 0); a cycle or a missing parent is an
/// error.
fn parents_first(description: &PlantDescription, file: &str) -> Result<Vec<usize>, String> {
    let mut order: Vec<usize> = Vec::with_capacity(description.parts.len());
    let mut placed = vec![false; description.parts.len()];
    while order.len() < description.parts.len() {
        let before = order.len();
        for (index, part) in description.parts.iter().enumerate() {
            if placed[index] {
                continue;
            }
            let ready = match &part.attach {
                None => true,
                Some(attach) => {
                    let parent = description.index_of(&attach.part).ok_or_else(|| {
                        format!(
                            "{file}: part {:?} attaches to {:?}, which is not a part of this plant",
                            part.name, attach.part
                        )
                    })?;
                    placed[parent]
                }
            };
            if ready {
                placed[index] = true;
                order.push(index);
            }
        }
        if order.len() == before {
            let stuck: Vec<&str> =
                (0..placed.len()).filter(|&i| !placed[i]).map(|i| description.parts[i].name.as_str()).collect();
            return Err(format!("{file}: the parts {} attach to each other in a cycle", stuck.join(", ")));
        }
    }
    Ok(order)
}

/// Where `part` hangs: its parent's place in `order`, the parent branch, the segment and the
/// position along it, and the angle.
fn attachment(
    description: &PlantDescription,
    parts: &[PartRef],
    order: &[usize],
    part: &PartDescription,
    attach: &AttachDescription,
    file: &str,
) -> Result<Attachment, String> {
    let parent_index = description.index_of(&attach.part).unwrap_or(0);
    let parent = traced_part(parts, description.parts[parent_index].traced_part(), file)?;
    let list = parent.segments;
    let branch_index = match &attach.branch {
        None => 0,
        Some(name) => list.branches.iter().position(|b| &b.name == name).ok_or_else(|| {
            format!(
                "{file}: part {:?} attaches to branch {name:?}, which part {:?} does not have",
                part.name, attach.part
            )
        })?,
    };
    let branch = &list.branches[branch_index];
    let (segment, at) = match (attach.at_s, attach.segment, attach.at) {
        (Some(at_s), None, None) => {
            if !(at_s.is_finite() && at_s >= 0.0 && at_s <= f64::from(branch.length) + 1e-3) {
                return Err(part_error(
                    file,
                    part,
                    format!("at_s {at_s} is outside branch {:?} (0 to {:.1} px)", branch.name, branch.length),
                ));
            }
            let at_s = at_s as f32;
            let segment =
                branch.segments.iter().position(|s| at_s <= s.s_range[1]).unwrap_or(branch.segments.len() - 1);
            let range = branch.segments[segment].s_range;
            let span = range[1] - range[0];
            (segment as u32, if span > 0.0 { ((at_s - range[0]) / span).clamp(0.0, 1.0) } else { 1.0 })
        }
        (None, Some(segment), at) => {
            if segment as usize >= branch.segments.len() {
                return Err(part_error(
                    file,
                    part,
                    format!(
                        "segment {segment} is beyond branch {:?}'s {} segments",
                        branch.name,
                        branch.segments.len()
                    ),
                ));
            }
            let at = at.unwrap_or(1.0);
            if !(0.0..=1.0).contains(&at) {
                return Err(part_error(file, part, format!("at {at} must be in [0, 1]")));
            }
            (segment, at as f32)
        }
        _ => return Err(part_error(file, part, "attach needs either at_s, or segment (with an optional at)")),
    };
    if !attach.angle_degrees.is_finite() {
        return Err(part_error(file, part, "angle_degrees is not finite"));
    }
    let position_in_order = order.iter().position(|&o| o == parent_index).unwrap_or(0) as u32;
    Ok(Attachment {
        part: position_in_order,
        branch: branch_index as u32,
        segment,
        at,
        angle: attach.angle_degrees.to_radians() as f32,
    })
}

fn part_preset(description: Option<&PartPresetDescription>) -> Result<PartPreset, String> {
    let Some(description) = description else { return Ok(PartPreset::default()) };
    for (name, value) in [
        ("mass_scale", description.mass_scale),
        ("stiffness_scale", description.stiffness_scale),
        ("damping_scale", description.damping_scale),
    ] {
        if let Some(value) = value
            && !(value.is_finite() && value > 0.0)
        {
            return Err(format!("preset.{name} {value} must be a positive number"));
        }
    }
    let named = match description.preset {
        Some(PresetName::Stiff) => 4.0,
        Some(PresetName::Floppy) => 0.25,
        Some(PresetName::Normal) | None => 1.0,
    };
    let stiffness = named * description.stiffness_scale.unwrap_or(1.0);
    Ok(PartPreset {
        mass_scale: description.mass_scale.unwrap_or(1.0) as f32,
        stiffness_scale: stiffness as f32,
        damping_scale: (f64::sqrt(named) * description.damping_scale.unwrap_or(1.0)) as f32,
    })
}

/// The plant file's bytes (pretty JSON, newline-terminated, deterministic).
pub fn plant_json(plant: &Plant) -> Vec<u8> {
    let mut bytes = serde_json::to_vec_pretty(plant).unwrap_or_default();
    bytes.push(b'\n');
    bytes
}
