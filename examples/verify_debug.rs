//! Prints every verification test of the first RANSAC circles in a cloud: `cargo run --release --example
//! verify_debug -- FILE TARGET`.
fn main() {
    use nozzle_grasp::segment::{self, RimPrior};
    let a: Vec<String> = std::env::args().collect();
    let cloud = nozzle_grasp::cloud::io::read(std::path::Path::new(&a[1]), None).unwrap();
    let t = nozzle_grasp::models::target(&a[2]).unwrap();
    let prior = RimPrior { min_confidence: 0.0, ..RimPrior::of(&t.nozzle) };
    let edges = segment::edge_points(&cloud);
    let sensor = segment::Sensor::of(&cloud);
    let view = segment::verify::View::new(&cloud);
    for fit in segment::find_circles(&edges, &prior, 1) {
        match segment::verify::verify(&view, &edges, &fit, &prior, &sensor) {
            Ok(rim) => {
                let weak = rim.evidence.weakest().unwrap();
                println!(
                    "centre {:.3?} r {:.1} mm: confidence {:.2}, weakest {:?} {:.3}",
                    rim.center,
                    rim.radius * 1e3,
                    rim.confidence,
                    weak.test,
                    weak.value
                );
            }
            Err(e) => println!("{e}"),
        }
    }
}
