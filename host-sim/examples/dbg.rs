use rollover_host_sim::body::{Body, BodyParams};
use rollover_host_sim::plant::{InfantPlant, PlantConfig};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let level: f32 = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(0.0);
    let mut body = Body::new(BodyParams::at_age(5.0)).unwrap();
    if args.get(2).is_some_and(|s| s == "nomus") { for m in body.muscles.iter_mut() { m.fmax = 0.0; } }
    if args.get(2).is_some_and(|s| s == "nolim") { for j in body.joints.iter_mut() { j.stiffness = 0.0; j.damping = 0.0; } }
    for (ji, j) in body.joints.iter().enumerate() {
        println!("{} uniform {:?}", j.name, body.uniform_activation_torque(ji));
    }
    let mut p = InfantPlant::new(&body, PlantConfig::default()).unwrap();
    println!("mass {}", p.simulated_mass());
    let cmd = [level; 146];
    let show = |p: &InfantPlant| { let ls = p.muscle_lengths(); let mut v: Vec<(f32, usize)> = ls.iter().enumerate().map(|(i,(l,vel))| (body.muscles[i].force(0.0, *l, *vel), i)).collect(); v.sort_by(|a,b| b.0.total_cmp(&a.0)); for (f,i) in v.iter().take(4) { let m=&body.muscles[*i]; println!("  {} F={:.1} l={:.3} fmax={:.0}", m.name, f, (ls[*i].0 - m.tendon_length)/m.optimal_length, m.fmax); } };
    show(&p);
    for t in 0..500 {
        match p.tick(&cmd) {
            Ok(f) => if t % 5 == 0 || t < 3 { show(&p); println!("t{t} g={:?} sep={:.4} v={:.3} m={}", f.gravity_head, p.max_joint_separation(), p.max_link_speed(), p.simulated_mass()); },
            Err(e) => { println!("{e}"); for (i,l) in p.link_poses().iter().enumerate() { println!("{} {:?}", body.links[i].name, l.translation); } break; }
        }
    }
}
