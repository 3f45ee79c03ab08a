//! Segment lists and plant assemblies: read, checked against the rules the simulation relies
//! on, and turned into the simulation's plant models.

use std::path::{Path, PathBuf};

use super::dds::{DdsLayout, DdsTexture, parse_dds};
use super::error::{LoadError, ensure, non_negative, positive};
use super::json::read_json;
use super::options::LoadOptions;
use super::resolver::{Resolver, absolute, folder_of};
use crate::format::plant::{self as plant_format, Plant, SegmentList};
use crate::format::scene::PlantInstance;
use crate::sim::plant::PlantModel;

/// Checks every parameter a simulation depends on. Values that would make it divide by zero or
/// blow up are refused here, so they are never simulated (docs/techniques.md §3.3; the check's
/// bad-parameter case injects such values and expects this refusal). `path` names the file in
/// the error.
pub fn validate_segment_list(path: &Path, list: &SegmentList) -> Result<(), LoadError> {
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
                    return Err(LoadError::out_of_range(path, name("parent"), parent.to_string(), "an earlier branch"));
                }
                let parent_segments = list.branches[parent as usize].segments.len();
                if segment as usize >= parent_segments {
                    return Err(LoadError::out_of_range(
                        path,
                        name("parent_segment"),
                        segment.to_string(),
                        "a segment of the parent",
                    ));
                }
            }
            _ => {
                return Err(LoadError::invalid(path, format!("{} and parent_segment go together", name("parent"))));
            }
        }
        let [x, y, w, h] = branch.strip_rect;
        if u64::from(x) + u64::from(w) > u64::from(strip.width) || u64::from(y) + u64::from(h) > u64::from(strip.height)
        {
            return Err(LoadError::out_of_range(
                path,
                name("strip_rect"),
                format!("{:?}", branch.strip_rect),
                "inside the strip",
            ));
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
                    return Err(LoadError::out_of_range(path, field(label), value.to_string(), "a finite number"));
                }
            }
            let at_least_zero = [
                ("length", segment.length),
                ("thickness_start", segment.thickness_start),
                ("thickness_end", segment.thickness_end),
                ("stiffness", segment.stiffness),
                ("damping", segment.damping),
                ("growth_start", segment.growth_start),
            ];
            for (label, value) in at_least_zero {
                if !non_negative(value) {
                    return Err(LoadError::out_of_range(path, field(label), value.to_string(), "a finite number >= 0"));
                }
            }
            if !positive(segment.mass) {
                return Err(LoadError::out_of_range(
                    path,
                    field("mass"),
                    segment.mass.to_string(),
                    "a finite number > 0",
                ));
            }
            if !positive(segment.growth_tau) {
                return Err(LoadError::out_of_range(
                    path,
                    field("growth_tau"),
                    segment.growth_tau.to_string(),
                    "a finite time > 0",
                ));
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

impl LoadedPlant {
    /// The segment list of every part, in the assembly's order.
    pub fn segment_lists(&self) -> Vec<&SegmentList> {
        self.parts.iter().map(|part| &part.segments).collect()
    }

    /// The simulation's model of this plant, placed and scaled by `instance`.
    pub fn model(&self, instance: &PlantInstance) -> PlantModel {
        PlantModel::assemble(&self.plant, &self.segment_lists(), instance)
    }
}

/// Loads and validates a segment list.
pub fn load_segment_list(path: &Path) -> Result<SegmentList, LoadError> {
    let list: SegmentList = read_json(path, plant_format::SEGMENT_LIST_FORMAT, plant_format::SEGMENT_LIST_VERSION)?;
    validate_segment_list(path, &list)?;
    Ok(list)
}

/// Checks a plant assembly against its parts.
pub fn validate_plant(path: &Path, plant: &Plant, parts: &[SegmentList]) -> Result<(), LoadError> {
    if plant.parts.is_empty() {
        return Err(LoadError::invalid(path, "no parts"));
    }
    for (index, part) in plant.parts.iter().enumerate() {
        ensure(path, positive(part.scale), format!("part {index} scale"), part.scale, "a finite number > 0")?;
        let preset = &part.preset;
        for (name, value) in [
            ("mass_scale", preset.mass_scale),
            ("stiffness_scale", preset.stiffness_scale),
            ("damping_scale", preset.damping_scale),
        ] {
            ensure(path, positive(value), format!("part {index} preset.{name}"), value, "a finite number > 0")?;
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
                    return Err(LoadError::out_of_range(
                        path,
                        format!("part {index} attach.part"),
                        attach.part.to_string(),
                        "an earlier part",
                    ));
                }
                let parent = &parts[attach.part as usize];
                let Some(branch) = parent.branches.get(attach.branch as usize) else {
                    return Err(LoadError::out_of_range(
                        path,
                        format!("part {index} attach.branch"),
                        attach.branch.to_string(),
                        "a branch of that part",
                    ));
                };
                if attach.segment as usize >= branch.segments.len() {
                    return Err(LoadError::out_of_range(
                        path,
                        format!("part {index} attach.segment"),
                        attach.segment.to_string(),
                        "a segment of that branch",
                    ));
                }
                if !(0.0..=1.0).contains(&attach.at) {
                    return Err(LoadError::out_of_range(
                        path,
                        format!("part {index} attach.at"),
                        attach.at.to_string(),
                        "0 to 1",
                    ));
                }
                if !attach.angle.is_finite() {
                    return Err(LoadError::out_of_range(
                        path,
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

/// Loads a plant assembly and its parts; references stay below the plant's folder.
pub fn load_plant(path: &Path, options: LoadOptions) -> Result<LoadedPlant, LoadError> {
    let folder = folder_of(path);
    let path = &absolute(path)?;
    load_plant_in(&Resolver::new(folder)?, path, options, &mut Vec::new())
}

/// [`load_plant`] with every reference kept below `root` instead of the plant's own folder: a
/// built plant (`build-out/plants/NAME.plant.json`) names its parts as `../parts/...`, so it loads
/// with the build folder as the root.
pub fn load_plant_under(path: &Path, root: &Path, options: LoadOptions) -> Result<LoadedPlant, LoadError> {
    let path = &absolute(path)?;
    load_plant_in(&Resolver::new(root)?, path, options, &mut Vec::new())
}

pub(super) fn load_plant_in(
    resolver: &Resolver,
    path: &Path,
    options: LoadOptions,
    files_read: &mut Vec<PathBuf>,
) -> Result<LoadedPlant, LoadError> {
    files_read.push(path.to_path_buf());
    let plant: Plant = resolver.read_json(path, plant_format::PLANT_FORMAT, plant_format::PLANT_VERSION)?;
    let mut parts = Vec::with_capacity(plant.parts.len());
    for part in &plant.parts {
        let part_path = resolver.resolve(path, &part.segments)?;
        files_read.push(part_path.clone());
        let segments: SegmentList =
            resolver.read_json(&part_path, plant_format::SEGMENT_LIST_FORMAT, plant_format::SEGMENT_LIST_VERSION)?;
        validate_segment_list(&part_path, &segments)?;
        let strip = if options.strip_textures {
            let strip_path = resolver.resolve(&part_path, &segments.strip.file)?;
            files_read.push(strip_path.clone());
            let texture = parse_dds(&strip_path, &resolver.read(&strip_path)?)?;
            if !matches!(texture.layout, DdsLayout::Rgba8 | DdsLayout::Bgra8) {
                let found = texture.layout.describe().into();
                return Err(LoadError::mismatch(&part_path, "the strip layout", "RGBA8".into(), &strip_path, found));
            }
            if (texture.width, texture.height) != (segments.strip.width, segments.strip.height) {
                return Err(LoadError::mismatch(
                    &part_path,
                    "the strip size",
                    format!("{}x{}", segments.strip.width, segments.strip.height),
                    &strip_path,
                    format!("{}x{}", texture.width, texture.height),
                ));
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
