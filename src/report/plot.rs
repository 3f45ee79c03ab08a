//! The reports' charts: log-log axes drawn as SVG with plotters, one frame for every chart and a
//! curve-per-series chart on top of it.

use std::ops::Range;

use anyhow::Result;
use plotters::prelude::*;

/// A chart on log-log axes; what [`svg`] hands to the code that draws the series.
pub type LogLogChart<'area, 'svg> = ChartContext<'area, SVGBackend<'svg>, Cartesian2d<LogCoord<f64>, LogCoord<f64>>>;

/// What a drawing step returns: plotters' error of the SVG backend.
pub type Drawn<T = ()> = Result<T, DrawingAreaErrorKind<std::io::Error>>;

/// The frame of a log-log chart: image size, caption, label areas, axis descriptions and ranges.
#[derive(Debug, Clone)]
pub struct Frame<'a> {
    pub size: (u32, u32),
    pub title: &'a str,
    pub title_size: u32,
    /// Heights of the x and the y label areas, pixels.
    pub label_areas: (u32, u32),
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub x_range: Range<f64>,
    pub y_range: Range<f64>,
}

/// Draws `frame` (white ground, caption, mesh), then `series`, then the legend, as SVG text.
pub fn svg(frame: &Frame, series: impl FnOnce(&mut LogLogChart) -> Drawn) -> Result<String> {
    let mut svg = String::new();
    draw(&mut svg, frame, series).map_err(|error| anyhow::anyhow!("plot: {error}"))?;
    Ok(svg)
}

fn draw(svg: &mut String, frame: &Frame, series: impl FnOnce(&mut LogLogChart) -> Drawn) -> Drawn {
    let root = SVGBackend::with_string(svg, frame.size).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(frame.title, ("sans-serif", frame.title_size))
        .margin(16)
        .x_label_area_size(frame.label_areas.0)
        .y_label_area_size(frame.label_areas.1)
        .build_cartesian_2d(frame.x_range.clone().log_scale(), frame.y_range.clone().log_scale())?;
    chart.configure_mesh().x_desc(frame.x_label).y_desc(frame.y_label).draw()?;
    series(&mut chart)?;
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    root.present()
}

/// An 860 x 540 log-log chart with one curve (line and dots) per named series; points with a
/// coordinate <= 0 are left out, and the axes span the rest with a margin of 1.5x.
pub fn curves(title: &str, x_label: &str, y_label: &str, series: &[(String, Vec<(f64, f64)>)]) -> Result<String> {
    let points = series.iter().flat_map(|(_, values)| values).filter(|(x, y)| *x > 0.0 && *y > 0.0);
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, 0.0f64, f64::INFINITY, 0.0f64);
    for &(x, y) in points {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    if !(x0.is_finite() && y0.is_finite()) {
        (x0, x1, y0, y1) = (1.0, 10.0, 1.0, 10.0);
    }
    let frame = Frame {
        size: (860, 540),
        title,
        title_size: 20,
        label_areas: (44, 70),
        x_label,
        y_label,
        x_range: x0 / 1.5..x1 * 1.5,
        y_range: y0 / 1.5..y1 * 1.5,
    };
    svg(&frame, |chart| {
        for (index, (name, values)) in series.iter().enumerate() {
            let colour = Palette99::pick(index).to_rgba();
            let values: Vec<(f64, f64)> = values.iter().copied().filter(|(x, y)| *x > 0.0 && *y > 0.0).collect();
            chart
                .draw_series(LineSeries::new(values.clone(), colour.stroke_width(2)))?
                .label(name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
            chart.draw_series(values.iter().map(|&point| Circle::new(point, 3, colour.filled())))?;
        }
        Ok(())
    })
}
