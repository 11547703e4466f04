//! Renders a panorama from the centre of every room of generated buildings, to look at them.
//!
//! `cargo run --release -p topomap-eval --example gallery -- OUTDIR SEED [SEED …]` writes
//! `OUTDIR/world<SEED>_room<k>.png` and `OUTDIR/world<SEED>.json` (the floor plan).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use topomap_features::image_io::save_gray_png;
use topomap_sim::generate::{GenParams, generate};
use topomap_sim::pose::Pose2;
use topomap_sim::render::{RenderParams, default_panorama};
use topomap_sim::world::{World, WorldParams};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let out = PathBuf::from(args.first().expect("usage: gallery OUTDIR SEED [SEED …]"));
    std::fs::create_dir_all(&out).unwrap();
    let camera = default_panorama().unwrap();
    for seed in &args[1..] {
        let seed: u64 = seed.parse().expect("seed");
        let g = generate(seed, &GenParams::default()).unwrap();
        std::fs::write(out.join(format!("world{seed}.json")), g.plan.to_json()).unwrap();
        let world = World::new(&g.plan, &WorldParams::default()).unwrap();
        println!(
            "world {seed}: {:?}, {} rooms, look-alike {:?}",
            g.layout,
            g.plan.rooms.len(),
            g.look_alike
        );
        for (k, room) in g.plan.rooms.iter().enumerate() {
            let c = room.centre();
            let view = world
                .render(
                    &Pose2::new(c[0], c[1], 0.0),
                    &camera,
                    &g.sessions[k % 2],
                    &RenderParams::default(),
                )
                .unwrap();
            save_gray_png(&view.image, &out.join(format!("world{seed}_room{k}.png"))).unwrap();
            println!(
                "  room {k} {}: {:?} wall {:?} floor {:?} fixtures {}",
                room.name,
                [room.min, room.max],
                room.wall,
                room.floor,
                room.fixtures.len()
            );
        }
    }
}
