use funnel::symbols::segments::{fit_single, Prefix};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let demo = funnel::log::load_demo(std::path::Path::new(&a[1]), &funnel::log::LoadOptions { skip_images: true, ..Default::default() }).unwrap();
    let p = Prefix::new(&demo);
    let w = vec![1.0 / (0.075f64 * 0.075); demo.dof()];
    let r: Vec<usize> = a[2..].iter().map(|x| x.parse().unwrap()).collect();
    for win in r.windows(2) {
        let f = fit_single(&p.range(win[0], win[1]), &w, 0.05);
        println!("{}..{}: rss {:.1} gain {:.3} per-sample {:.2}", win[0], win[1], f.rss, f.gain, f.rss / (win[1]-win[0]) as f64);
    }
}
