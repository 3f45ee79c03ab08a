//! The documented range of every count in a scene that multiplies the work of a step (and of the
//! check's extreme cases, which rerun a scene's threads with up to 64 times its substeps): a scene
//! outside them is refused when it is built and when it is loaded, naming the key. The README's
//! "Limits" table lists them.

use super::scene::Scene;

/// `silk.substeps`: 1 to this. The shipped 16 is accurate for 20 links; the research needed 32
/// for a 1:1000 mass ratio and 64 for a 1000-link thread at rest.
pub const MAX_SILK_SUBSTEPS: u32 = 256;
/// `silk.iterations`: 1 to this (substeps are the better use of the same work).
pub const MAX_SILK_ITERATIONS: u32 = 64;
/// `links` of one thread: 1 to this.
pub const MAX_SILK_LINKS: u32 = 100_000;
/// The links of all threads of a scene together.
pub const MAX_SILK_TOTAL_LINKS: u64 = 1_000_000;
/// Link projections of one fixed step over all threads (links x substeps x iterations).
pub const MAX_SILK_PROJECTIONS_PER_STEP: u64 = 100_000_000;
/// `particles.capacity`: particles alive at once.
pub const MAX_PARTICLE_CAPACITY: u32 = 10_000_000;
/// `particles.emitters`, `particles.queries` and `picking.points`: entries of each list.
pub const MAX_LIST_ENTRIES: usize = 4096;
/// `picking.window_radius`, texels.
pub const MAX_PICKING_WINDOW_RADIUS: u32 = 1024;
/// `plants`: instances in a scene.
pub const MAX_PLANT_INSTANCES: usize = 100_000;

/// The first count of `scene` outside its range, as `key = value must be in RANGE`.
pub fn check_work_ranges(scene: &Scene) -> Result<(), String> {
    let within = |key: &str, value: u64, low: u64, high: u64| {
        if (low..=high).contains(&value) { Ok(()) } else { Err(format!("{key} = {value} must be in {low}..={high}")) }
    };
    within("plants (instances)", scene.plants.len() as u64, 0, MAX_PLANT_INSTANCES as u64)?;
    if let Some(silk) = &scene.silk {
        within("silk.substeps", u64::from(silk.substeps), 1, u64::from(MAX_SILK_SUBSTEPS))?;
        within("silk.iterations", u64::from(silk.iterations), 1, u64::from(MAX_SILK_ITERATIONS))?;
        for thread in &silk.threads {
            within(
                &format!("silk thread {:?}: links", thread.name),
                u64::from(thread.links),
                1,
                u64::from(MAX_SILK_LINKS),
            )?;
        }
        let links: u64 = silk.threads.iter().map(|thread| u64::from(thread.links)).sum();
        within("silk: the links of all threads", links, 0, MAX_SILK_TOTAL_LINKS)?;
        let projections = links * u64::from(silk.substeps) * u64::from(silk.iterations);
        within("silk: links x substeps x iterations per step", projections, 0, MAX_SILK_PROJECTIONS_PER_STEP)?;
    }
    if let Some(particles) = &scene.particles {
        within("particles.capacity", u64::from(particles.capacity), 0, u64::from(MAX_PARTICLE_CAPACITY))?;
        within("particles.emitters (entries)", particles.emitters.len() as u64, 0, MAX_LIST_ENTRIES as u64)?;
        within("particles.queries (entries)", particles.queries.len() as u64, 0, MAX_LIST_ENTRIES as u64)?;
    }
    if let Some(picking) = &scene.picking {
        within("picking.window_radius", u64::from(picking.window_radius), 0, u64::from(MAX_PICKING_WINDOW_RADIUS))?;
        within("picking.points (entries)", picking.points.len() as u64, 0, MAX_LIST_ENTRIES as u64)?;
    }
    Ok(())
}
