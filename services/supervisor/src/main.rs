//! The rfs-swarm supervisor.
fn main() {
    println!("rfs-swarm supervisor");
}
