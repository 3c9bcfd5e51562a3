//! Segmentations of one log on one time axis, as SVG: ground truth, Funnel's controllers
//! and a baseline's models, each segment coloured by its label.

pub use super::fit::segments_of;

/// One segmentation: (first sample, label) of every segment, in time order.
pub struct Row {
    pub name: String,
    pub segments: Vec<(usize, usize)>,
}

const PALETTE: [&str; 12] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf", "#393b79", "#e7ba52",
];

/// The rows as bands over `times` (seconds of each sample), with a time axis.
pub fn timeline_svg(title: &str, times: &[f64], rows: &[Row]) -> String {
    let (w, left, band, gap, top) = (1200.0, 170.0, 34.0, 14.0, 40.0);
    let h = top + rows.len() as f64 * (band + gap) + 50.0;
    let t_end = times.last().copied().unwrap_or(1.0).max(1e-9);
    let x = |t: f64| left + (w - left - 20.0) * t / t_end;
    let time_of = |s: usize| times.get(s).copied().unwrap_or(t_end);
    let mut s = format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">"#
    );
    s += &format!(
        r#"<rect width="{w}" height="{h}" fill="white"/><text x="{}" y="22" text-anchor="middle" font-size="14">{title}</text>"#,
        w / 2.0
    );
    for (r, row) in rows.iter().enumerate() {
        let y = top + r as f64 * (band + gap);
        let distinct = {
            let mut l: Vec<usize> = row.segments.iter().map(|s| s.1).collect();
            l.sort_unstable();
            l.dedup();
            l.len()
        };
        s += &format!(
            r#"<text x="{}" y="{}" text-anchor="end">{}</text>"#,
            left - 8.0,
            y + band / 2.0 - 2.0,
            row.name
        );
        s += &format!(
            r#"<text x="{}" y="{}" text-anchor="end" fill="gray">{} segments, {distinct} labels</text>"#,
            left - 8.0,
            y + band / 2.0 + 12.0,
            row.segments.len()
        );
        for (i, &(start, label)) in row.segments.iter().enumerate() {
            let end = row.segments.get(i + 1).map_or(t_end, |n| time_of(n.0));
            let (x0, x1) = (x(time_of(start)), x(end));
            s += &format!(
                r#"<rect x="{x0:.2}" y="{y}" width="{:.2}" height="{band}" fill="{}" stroke="white" stroke-width="0.3"/>"#,
                (x1 - x0).max(0.3),
                PALETTE[label % PALETTE.len()]
            );
        }
    }
    let axis_y = top + rows.len() as f64 * (band + gap);
    s += &format!(
        r#"<line x1="{left}" y1="{axis_y}" x2="{}" y2="{axis_y}" stroke="black"/>"#,
        w - 20.0
    );
    let step = [1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 60.0, 120.0, 300.0, 600.0]
        .into_iter()
        .find(|&st| t_end / st <= 12.0)
        .unwrap_or(1200.0);
    let mut t = 0.0;
    while t <= t_end + 1e-9 {
        s += &format!(
            r#"<line x1="{xx:.1}" y1="{axis_y}" x2="{xx:.1}" y2="{}" stroke="black"/><text x="{xx:.1}" y="{}" text-anchor="middle">{t:.0}</text>"#,
            axis_y + 5.0,
            axis_y + 18.0,
            xx = x(t)
        );
        t += step;
    }
    s += &format!(
        r#"<text x="{}" y="{}" text-anchor="middle">time (s)</text>"#,
        (left + w) / 2.0,
        axis_y + 36.0
    );
    s + "</svg>\n"
}

/// Ground truth (when the demo has it), Funnel's controllers and the LGS models on one
/// time axis.
pub fn comparison_svg(
    demo: &crate::log::Demo,
    funnel: Vec<(usize, usize)>,
    funnel_k: usize,
    lgs: &super::fit::LgsFit,
) -> String {
    let mut rows = Vec::new();
    if let Some(t) = &demo.truth {
        let objects: Vec<usize> = t.iter().map(|s| s.object).collect();
        rows.push(Row {
            name: "ground truth".into(),
            segments: segments_of(&objects, 0),
        });
    }
    rows.push(Row {
        name: format!("Funnel (K = {funnel_k})"),
        segments: funnel,
    });
    rows.push(Row {
        name: format!("LGS {:?} (K = {})", lgs.form, lgs.k),
        segments: lgs.segments(),
    });
    let title = format!("{}: segmentations", demo.source.display());
    timeline_svg(&title, &demo.times, &rows)
}

#[cfg(test)]
mod tests {
    #[test]
    fn segments_and_svg() {
        assert_eq!(
            super::segments_of(&[0, 0, 1, 1, 0], 3),
            vec![(3, 0), (5, 1), (7, 0)]
        );
        let rows = [super::Row {
            name: "a".into(),
            segments: vec![(0, 0), (5, 1)],
        }];
        let svg = super::timeline_svg(
            "t",
            &[0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0],
            &rows,
        );
        assert_eq!(svg.matches("<rect").count(), 3);
        assert!(svg.contains("2 segments, 2 labels"));
    }
}
