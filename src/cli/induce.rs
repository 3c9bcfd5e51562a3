use anyhow::{Context, Result};

#[derive(Clone, Copy, clap::ValueEnum)]
pub(crate) enum Format {
    Python,
    Json,
}

/// Parse a trace of non-negative integers separated by commas and/or white space.
pub(crate) fn parse_trace(text: &str, source: &str) -> Result<Vec<usize>> {
    text.split(|c: char| c == ',' || c.is_whitespace())
        .filter(|s| !s.is_empty())
        .enumerate()
        .map(|(i, s)| {
            s.parse::<usize>().with_context(|| {
                format!(
                    "{source}: item {} ('{s}') is not a non-negative integer",
                    i + 1
                )
            })
        })
        .collect()
}

pub(crate) fn induce(input: &str, format: Format) -> Result<()> {
    let (text, source) = if input == "-" {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut std::io::stdin(), &mut s)
            .context("reading standard input")?;
        (s, "standard input".to_string())
    } else {
        (
            std::fs::read_to_string(input).with_context(|| format!("cannot read {input}"))?,
            input.to_string(),
        )
    };
    let trace = parse_trace(&text, &source)?;
    let program = crate::program::induce(&trace);
    match format {
        Format::Python => print!("{}", crate::program::to_python(&program)),
        Format::Json => println!(
            "{}",
            serde_json::to_string_pretty(&crate::program::to_json(&program))?
        ),
    }
    Ok(())
}
