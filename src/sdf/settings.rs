//! The settings of the distance-field stage, shared by `sprig sdf` (flags) and the asset graph's
//! manifest (TOML, embedded as is): one struct, one validation, one set of defaults.

use serde::{Deserialize, Serialize};

use crate::image_io::{Channel, DEFAULT_MAX_PIXELS};

/// How the distances are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Grevera's dead reckoning (CVIU 95(3), 2004), with reverse row sweeps and an exact squared
    /// distance test: exact inside the 8-bit band, within 0.1 px everywhere.
    #[default]
    DeadReckoning,
    /// An exact Euclidean transform (Meijster et al. 2000 / Felzenszwalb and Huttenlocher 2012).
    Exact,
}

impl Method {
    /// The name written into sidecars and reports.
    pub fn sidecar_method(self) -> sprig_runtime::format::sdf::SdfMethod {
        match self {
            Self::DeadReckoning => sprig_runtime::format::sdf::SdfMethod::DeadReckoning,
            Self::Exact => sprig_runtime::format::sdf::SdfMethod::Exact,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::DeadReckoning => "dead-reckoning",
            Self::Exact => "exact",
        }
    }
}

/// Every setting of one mask-to-field conversion. Field names are the `sprig sdf` flag names; in a
/// TOML manifest they read `spread = 12`, `size = [64, 64]`. Unknown keys are refused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct SdfSettings {
    /// The transform.
    pub method: Method,
    /// Channel holding the mask; `None` picks alpha when the image has one, else luma.
    pub channel: Option<Channel>,
    /// Pixels whose coverage is at least this are inside. In [0, 1].
    pub threshold: f32,
    /// Distance in output pixels mapped to the ends of the 8-bit range. Finite, > 0.
    pub spread: f32,
    /// Place the edge inside partially covered pixels from their coverage (Gustavson and Strand
    /// 2011) instead of thresholding.
    pub subpixel: bool,
    /// Output size `[width, height]`: the field is computed at source resolution and resampled
    /// (Green 2007). Excludes `downsample`.
    pub size: Option<[u32; 2]>,
    /// Output size as the source size divided by this factor (rounded). Excludes `size`.
    pub downsample: Option<u32>,
    /// Write the full mip chain into DDS outputs, each level a field for its own resolution.
    pub mips: bool,
    /// Use the DX10 header (`DXGI_FORMAT_A8_UNORM`) for A8 DDS outputs.
    pub dx10: bool,
    /// Refuse sources with more pixels than this.
    pub max_pixels: u64,
}

impl Default for SdfSettings {
    fn default() -> Self {
        Self {
            method: Method::default(),
            channel: None,
            threshold: 0.5,
            spread: 8.0,
            subpixel: false,
            size: None,
            downsample: None,
            mips: false,
            dx10: false,
            max_pixels: DEFAULT_MAX_PIXELS,
        }
    }
}

/// The largest side sprig converts: the largest texture side of current GPUs (D3D11/12, Vulkan
/// minimums), which also keeps dead reckoning's offsets in 16 bits.
pub const MAX_SIDE: u32 = 16384;

/// A setting outside its allowed range. `setting` is the manifest key and the flag name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("setting {setting} = {value} is not allowed: {allowed}")]
pub struct SettingError {
    pub setting: &'static str,
    pub value: String,
    pub allowed: String,
}

impl SettingError {
    fn new(setting: &'static str, value: impl ToString, allowed: impl Into<String>) -> Self {
        Self { setting, value: value.to_string(), allowed: allowed.into() }
    }
}

impl SdfSettings {
    /// Checks every setting on its own and against the others (not against a source: see
    /// [`SdfSettings::output_size`]). The error names the first offending setting and its range.
    pub fn validate(&self) -> Result<(), SettingError> {
        if !(self.threshold >= 0.0 && self.threshold <= 1.0) {
            return Err(SettingError::new("threshold", self.threshold, "a number in [0, 1]"));
        }
        if !(self.spread.is_finite() && self.spread > 0.0) {
            return Err(SettingError::new("spread", self.spread, "a finite number of output pixels > 0"));
        }
        if self.subpixel && self.threshold != 0.5 {
            return Err(SettingError::new(
                "threshold",
                self.threshold,
                "0.5 with subpixel: the coverage itself places the edge",
            ));
        }
        if self.subpixel && self.method == Method::Exact {
            return Err(SettingError::new(
                "method",
                "exact",
                "dead-reckoning with subpixel (the coverage-aware transform is a vector propagation)",
            ));
        }
        if let Some([width, height]) = self.size {
            if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
                return Err(SettingError::new(
                    "size",
                    format!("{width}x{height}"),
                    format!("both sides in 1..={MAX_SIDE}"),
                ));
            }
            if self.downsample.is_some() {
                return Err(SettingError::new("size", format!("{width}x{height}"), "only one of size and downsample"));
            }
        }
        if let Some(factor) = self.downsample
            && factor == 0
        {
            return Err(SettingError::new("downsample", factor, "an integer >= 1"));
        }
        if self.max_pixels == 0 {
            return Err(SettingError::new("max-pixels", self.max_pixels, "an integer >= 1"));
        }
        Ok(())
    }

    /// The level-0 output size for a source of `width x height`, checked against it: sprig only
    /// shrinks, and keeps the aspect ratio within 2 % so distances stay isotropic.
    pub fn output_size(&self, width: u32, height: u32) -> Result<(u32, u32), SettingError> {
        let (out_width, out_height, setting, value) = match (self.size, self.downsample) {
            (Some([w, h]), _) => (w, h, "size", format!("{w}x{h}")),
            (None, Some(factor)) => {
                let shrink = |side: u32| ((f64::from(side) / f64::from(factor)).round() as u32).max(1);
                (shrink(width), shrink(height), "downsample", factor.to_string())
            }
            (None, None) => return Ok((width, height)),
        };
        if out_width > width || out_height > height {
            return Err(SettingError::new(
                setting,
                value,
                format!("an output no larger than the {width}x{height} source (sprig only shrinks fields)"),
            ));
        }
        let scale_x = f64::from(width) / f64::from(out_width);
        let scale_y = f64::from(height) / f64::from(out_height);
        if (scale_x / scale_y - 1.0).abs() > 0.02 {
            return Err(SettingError::new(
                setting,
                value,
                format!(
                    "an output of the {width}x{height} source's aspect ratio (within 2 %): it would be scaled \
                     {scale_x:.3}x horizontally and {scale_y:.3}x vertically"
                ),
            ));
        }
        Ok((out_width, out_height))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_match_the_documented_values() {
        let settings = SdfSettings::default();
        assert_eq!(settings.validate(), Ok(()));
        assert_eq!((settings.threshold, settings.spread, settings.method), (0.5, 8.0, Method::DeadReckoning));
    }

    #[test]
    fn manifest_toml_embeds_the_settings_and_refuses_unknown_keys() {
        let settings: SdfSettings = toml::from_str("spread = 12\nsize = [64, 32]\nmethod = \"exact\"").expect("parse");
        assert_eq!(settings.spread, 12.0);
        assert_eq!(settings.size, Some([64, 32]));
        assert_eq!(settings.method, Method::Exact);
        assert_eq!(settings.threshold, 0.5);
        let error = toml::from_str::<SdfSettings>("sprad = 12").expect_err("unknown key");
        assert!(error.to_string().contains("sprad"), "{error}");
    }

    #[test]
    fn validation_names_the_setting_and_its_range() {
        let cases = [
            (SdfSettings { spread: f32::NAN, ..Default::default() }, "spread"),
            (SdfSettings { spread: 0.0, ..Default::default() }, "spread"),
            (SdfSettings { spread: f32::INFINITY, ..Default::default() }, "spread"),
            (SdfSettings { threshold: 1.5, ..Default::default() }, "threshold"),
            (SdfSettings { threshold: f32::NAN, ..Default::default() }, "threshold"),
            (SdfSettings { downsample: Some(0), ..Default::default() }, "downsample"),
            (SdfSettings { size: Some([0, 4]), ..Default::default() }, "size"),
            (SdfSettings { size: Some([4, 4]), downsample: Some(2), ..Default::default() }, "size"),
            (SdfSettings { subpixel: true, threshold: 0.4, ..Default::default() }, "threshold"),
            (SdfSettings { subpixel: true, method: Method::Exact, ..Default::default() }, "method"),
            (SdfSettings { max_pixels: 0, ..Default::default() }, "max-pixels"),
        ];
        for (settings, setting) in cases {
            let error = settings.validate().expect_err(setting);
            assert_eq!(error.setting, setting);
            assert!(error.to_string().starts_with(&format!("setting {setting} = ")), "{error}");
        }
    }

    #[test]
    fn output_size_only_shrinks_and_keeps_the_aspect_ratio() {
        let settings = SdfSettings { downsample: Some(64), ..Default::default() };
        assert_eq!(settings.output_size(4096, 4096), Ok((64, 64)));
        let by_four = SdfSettings { downsample: Some(4), ..Default::default() };
        assert_eq!(by_four.output_size(100, 60), Ok((25, 15)));
        assert_eq!(by_four.output_size(1001, 601), Ok((250, 150)));
        // 100x60 / 64 would be 2x1: scaled 50x and 60x, refused rather than distorted.
        assert_eq!(settings.output_size(100, 60).expect_err("aspect").setting, "downsample");
        let grow = SdfSettings { size: Some([512, 512]), ..Default::default() };
        assert_eq!(grow.output_size(256, 256).expect_err("grows").setting, "size");
        let squash = SdfSettings { size: Some([64, 16]), ..Default::default() };
        assert_eq!(squash.output_size(256, 256).expect_err("aspect").setting, "size");
        assert_eq!(SdfSettings::default().output_size(7, 3), Ok((7, 3)));
    }
}
