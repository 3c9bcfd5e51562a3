use super::args::{bundled_demo, LoadArgs, MethodArgs, StoreArgs};
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Default)]
pub(crate) struct TuiArgs {
    /// MCAP file or rosbag2 folder (default: the bundled demo).
    pub(crate) log: Option<PathBuf>,
    #[command(flatten)]
    pub(crate) method: MethodArgs,
    #[command(flatten)]
    pub(crate) load: LoadArgs,
    #[command(flatten)]
    pub(crate) store: StoreArgs,
    /// Colours: auto (256, or 24-bit when COLORTERM says so), 256, truecolor, none.
    /// NO_COLOR turns colour off whatever this says.
    #[arg(long, default_value = "auto",
          value_parser = clap::builder::PossibleValuesParser::new(["auto", "256", "truecolor", "none"]))]
    pub(crate) color: String,
    /// Start with the mouse off (it blocks the terminal's text selection over SSH); m
    /// toggles it.
    #[arg(long)]
    pub(crate) no_mouse: bool,
    /// Camera frames: auto (a terminal image protocol, kitty, sixel or iTerm2, when the
    /// terminal answers with one; not asked inside tmux), halfblocks, or protocol (ask
    /// even inside tmux).
    #[arg(long, default_value = "auto")]
    pub(crate) images: crate::tui::graphics::ImageMode,
    /// Grounding networks (from `funnel ground`): the camera pane marks G where the
    /// symbol in force reads its goal off the frame.
    #[arg(long, value_name = "DIR")]
    pub(crate) grounding: Option<PathBuf>,
    /// Follow a log still being recorded: the run explains it as chunks land, the cursor
    /// stays with the newest step (step back or pause to look; f goes back to live), and
    /// once the writer closes the file the run is the finished log's.
    #[arg(long)]
    pub(crate) follow: bool,
    /// With --follow: finish after this many seconds without new data.
    #[arg(long, value_name = "SECS", default_value_t = 30.0)]
    pub(crate) quiet_after: f64,
}

pub(crate) fn tui(a: TuiArgs) -> Result<()> {
    let color = crate::tui::theme::ColorMode::detect(Some(&a.color))
        .map_err(|e| anyhow::anyhow!("--color: {e}"))?;
    if !std::io::IsTerminal::is_terminal(&std::io::stdout()) {
        anyhow::bail!(
            "the workbench needs a terminal; for a log without one, use `funnel run LOG`"
        );
    }
    let log = a.log.clone().unwrap_or_else(bundled_demo);
    let inputs = a.method.inputs()?;
    let options = a.load.options()?;
    let images = a.images;
    if a.follow && !(a.quiet_after.is_finite() && a.quiet_after > 0.0) {
        anyhow::bail!(
            "--quiet-after is a number of seconds above 0, got {}",
            a.quiet_after
        );
    }
    let source = if a.follow {
        crate::tui::Opening::Follow {
            path: log,
            options,
            quiet: std::time::Duration::from_secs_f64(a.quiet_after),
        }
    } else {
        crate::tui::Opening::Read { path: log, options }
    };
    crate::tui::run(crate::tui::Options {
        log: source,
        inputs,
        store: a.store.store().root().to_path_buf(),
        color,
        mouse: !a.no_mouse,
        images,
        grounding: a.grounding.clone(),
    })
}
