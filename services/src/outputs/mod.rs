//! What the commands write: the result's tables and the output files' checks, the HTML
//! report, the plots, the provenance, the result file read back, the progress bars.

pub mod html_report;
pub mod noise_units;
pub mod plots;
pub mod progress_bars;
pub mod provenance;
pub mod result_file;
pub mod tables;
