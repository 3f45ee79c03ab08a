//! The plant subsystem: every plant of a scene, stepped in parallel over plants, and their skins.

use std::sync::Arc;

use rayon::prelude::*;

use super::plant::{Plant, PlantModel};
use super::skin::{SkinMesh, skin_plant};
use super::{StateHasher, StepContext};

/// Every plant of the scene and, when skinning is on, its skin.
#[derive(Debug, Clone)]
pub struct Plants {
    pub plants: Vec<Plant>,
    /// One mesh per plant, rebuilt every step; empty when skinning is off.
    pub skins: Vec<SkinMesh>,
    skinning: bool,
}

impl Plants {
    pub fn new(models: Vec<Arc<PlantModel>>, time: f64, skinning: bool) -> Self {
        let plants: Vec<Plant> = models.into_iter().map(|model| Plant::new(model, time)).collect();
        let mut skins = Vec::new();
        if skinning {
            skins = vec![SkinMesh::default(); plants.len()];
            for (plant, skin) in plants.iter().zip(&mut skins) {
                skin_plant(plant, skin);
            }
        }
        Self { plants, skins, skinning }
    }

    /// Steps every plant, in parallel over plants; each plant's work touches only that plant.
    pub fn step(&mut self, context: &StepContext<'_>) {
        let step_one = |plant: &mut Plant| plant.step(context.h, context.time, context.environment, context.terrain);
        if self.skinning {
            self.plants.par_iter_mut().zip(self.skins.par_iter_mut()).for_each(|(plant, skin)| {
                step_one(plant);
                skin_plant(plant, skin);
            });
        } else {
            self.plants.par_iter_mut().for_each(step_one);
        }
    }

    pub fn segment_count(&self) -> usize {
        self.plants.iter().map(|plant| plant.model.segments.len()).sum()
    }

    pub fn hash_state(&self, hasher: &mut StateHasher) {
        hasher.write_u64(self.plants.len() as u64);
        for plant in &self.plants {
            plant.hash_state(hasher);
        }
    }
}
