//! The workbench: step through inference on a log in the terminal, one run or two side
//! by side. The engine runs on worker threads ([`worker`]); this thread owns the
//! [`state::State`], turns keys into commands, and redraws from the latest snapshots
//! only when something changed, at most ~30 times a second.

mod app;
pub mod graphics;
pub mod keymap;
pub mod panes;
pub mod plot;
pub mod state;
mod terminal;
pub mod theme;
pub mod view;
pub mod worker;

pub use app::{App, Opening, Options};
pub use terminal::{draw, run};
