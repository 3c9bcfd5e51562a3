fn main() {
    let a: Vec<String> = std::env::args().collect();
    let demo = funnel::log::load_demo(std::path::Path::new(&a[1]), &funnel::log::LoadOptions { skip_images: true, ..Default::default() }).unwrap();
    let (s, e): (usize, usize) = (a[2].parse().unwrap(), a[3].parse().unwrap());
    let tr = demo.truth.as_ref().unwrap();
    for t in s..e {
        println!("{t} seg {} obj {} gain {:.2} th {:?} u {:?}", tr[t].segment, tr[t].object, tr[t].gain,
          demo.position(t).iter().map(|x| format!("{x:.4}")).collect::<Vec<_>>(), demo.velocity(t).iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>());
    }
}
#[allow(dead_code)]
fn unused() {}
