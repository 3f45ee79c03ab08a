//! The measurement reports (`sprig sdf-report`, `sprig sim-report`) and their small shared
//! toolkit: log-log SVG charts, CSV and Markdown tables, and medians of timed runs. Each report
//! measures and renders its files; its command only validates arguments and writes them.

pub mod plot;
pub mod sdf;
pub mod sim;
pub mod table;
pub mod timing;
