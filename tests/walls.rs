//! Rigid walls (MODEL.md 3): no bead ever leaves the box, a bead closer than rc_rep to a wall is
//! not moved in that step (exactly), and a cell pushed against a wall stays a sensible ring.

mod runner;

use tissue_ecs::init::Configuration;
use tissue_ecs::output::Tables;
use tissue_ecs::params::Params;
use tissue_ecs::scene::Frame;
use tissue_ecs::sim::{Simulation, WorldConfig};
use tissue_ecs::tissue::{Beads, SimBox, StepParams};

/// One ring of `m` beads of radius `r` centred at (cx, cy), polarity `theta`.
fn ring(m: usize, r: f64, cx: f64, cy: f64, theta: f64) -> Configuration {
    let mut c = Configuration {
        ring_start: vec![0],
        ..Configuration::default()
    };
    for k in 0..m {
        let phi = std::f64::consts::TAU * k as f64 / m as f64;
        c.x.push(cx + r * phi.cos());
        c.y.push(cy + r * phi.sin());
    }
    c.ring_start.push(m as u32);
    c.theta.push(theta);
    c
}

fn walled(conf: Configuration, p: &Params, side: f64) -> Simulation {
    let mut sim =
        Simulation::with_config(conf, &WorldConfig::uniform(p, side, 0.2), Tables::new(None))
            .unwrap();
    sim.world.resource_mut::<SimBox>().rigid = true;
    sim.world.resource_mut::<StepParams>().frame = Frame::Lab;
    sim
}

/// A cell straddling the left wall's rc_rep band: after one step every bead that started within
/// rc_rep of a wall is exactly where it was, and every other bead has moved.
#[test]
fn beads_within_rc_rep_of_a_wall_are_not_moved() {
    let p = Params::default();
    // Radius 1 (inflating towards 2.65), centre 1.1 from the left wall: beads down to x = 0.1.
    let mut sim = walled(ring(50, 1.0, 1.1, 5.0, 0.0), &p, 10.0);
    let before = sim.world.resource::<Beads>().clone();
    assert!(sim.advance(1, false).is_none());
    let after = sim.world.resource::<Beads>();
    let (mut frozen, mut moved) = (0, 0);
    for i in 0..before.len() {
        let (x, y) = (before.x[i], before.y[i]);
        let d = tissue_ecs::geometry::wall_distance(x, y, 10.0);
        if d < p.rc_rep {
            assert_eq!(
                (after.x[i], after.y[i]),
                (x, y),
                "bead {i} at {d} from a wall moved"
            );
            frozen += 1;
        } else {
            assert_ne!(
                (after.x[i], after.y[i]),
                (x, y),
                "bead {i} at {d} did not move"
            );
            moved += 1;
        }
    }
    assert!(frozen >= 3 && moved > 40, "{frozen} frozen, {moved} moved");
}

/// A motile cell (the paper's F_mot, D_r = 0) driven into the left wall for 2e4 steps: it
/// reaches the wall, no bead crosses it, and the ring stays simple (no two bonds cross), keeps
/// most of its free area and stays round-ish.
#[test]
fn a_cell_pushed_against_a_wall_keeps_a_sensible_shape() {
    let p = Params {
        d_r: 0.0,
        ..Params::default()
    };
    let side = 10.0;
    // Start from the free equilibrium ring (radius M l / 2 pi with l = 0.265568).
    let r_free = 50.0 * 0.265568 / std::f64::consts::TAU;
    let mut sim = walled(ring(50, r_free, 5.0, 5.0, std::f64::consts::PI), &p, side);
    assert!(sim.advance(20_000, true).is_none());
    let b = sim.world.resource::<Beads>();
    let (x, y) = b.ring(0);
    let min_x = x.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(
        (0.0..p.rc_rep).contains(&min_x),
        "the cell reached the wall: min x {min_x}"
    );
    assert!(x.iter().chain(y).all(|v| (0.0..=side).contains(v)));
    let area = tissue_ecs::geometry::area(x, y);
    // The free cell's radius: M l / (2 pi) with the Young-Laplace bond length 0.265568.
    let free = std::f64::consts::PI * (50.0 * 0.265568 / std::f64::consts::TAU).powi(2);
    // Measured: 87% of the free area, S = 3.57 (a circle: 3.545): flattened, not crushed.
    assert!(
        area > 0.8 * free && area < 1.05 * free,
        "area {area}, free {free}"
    );
    let s = tissue_ecs::geometry::shape_index(x, y);
    assert!(s < 3.8, "shape index {s}");
    let m = x.len();
    let cross = |a: usize, b: usize| {
        let (p1, p2) = ((x[a], y[a]), (x[(a + 1) % m], y[(a + 1) % m]));
        let (q1, q2) = ((x[b], y[b]), (x[(b + 1) % m], y[(b + 1) % m]));
        let o = |a: (f64, f64), b: (f64, f64), c: (f64, f64)| {
            (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0)
        };
        o(p1, p2, q1) * o(p1, p2, q2) < 0.0 && o(q1, q2, p1) * o(q1, q2, p2) < 0.0
    };
    for a in 0..m {
        for b in a + 2..m {
            if (b + 1) % m != a {
                assert!(!cross(a, b), "bonds {a} and {b} cross");
            }
        }
    }
}

/// A crowded active tissue in a rigid box for 2e4 steps: the run completes (a bead outside the
/// box would stop it) and every frame has every bead inside [0, L]^2.
#[test]
fn no_bead_crosses_a_wall_in_a_long_active_run() {
    let dir = tempfile::tempdir().unwrap();
    let (run, _) = runner::run_scene_text(
        dir.path(),
        "walls",
        "Scene(seed: 4, box: Rigid(side: 12.0), cells: Random(count: 24, beads: 20, radius: 0.7),
           params: (k_adh: 3.0, f_mot: 0.5, d_r: 1.0), stages: [Passive(steps: 2000), Active(steps: 20000)],
           output: (frames: (trigger: Periodic(period: 500))))",
        &[],
    );
    let mut frames = 0;
    tissue_ecs::analysis::run::for_each_frame(&run, None, None, |_, _, _, b| {
        frames += 1;
        assert!(b.x.iter().chain(&b.y).all(|v| (0.0..=12.0).contains(v)));
        Ok(())
    })
    .unwrap();
    assert_eq!(frames, 45);
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["box_kind"], "rigid");
}

#[test]
fn a_centre_of_mass_frame_with_walls_is_refused() {
    let text = "(seed: 1, box: Rigid(side: 12.0), cells: Random(count: 2, beads: 20),
                 frame: CentreOfMass, stages: [Passive(steps: 10)])";
    let e = tissue_ecs::scene::LoadedScene::from_text("w.ron".into(), text, &[]).unwrap_err();
    assert!(e.to_string().contains("field `frame`"), "{e}");
}

/// Random placement in a walled box keeps every circle `gap` clear of the walls, so no bead
/// starts frozen.
#[test]
fn placement_with_walls_keeps_the_circles_off_the_walls() {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let c = tissue_ecs::init::random_circles(
        &mut rng,
        12.0,
        &tissue_ecs::init::Circles {
            count: 30,
            beads: 20,
            radius: 0.8,
            gap: 0.18,
            jitter: 0.0,
            walls: true,
            placement: tissue_ecs::init::Placement::Uniform,
        },
    )
    .unwrap();
    let closest =
        c.x.iter()
            .zip(&c.y)
            .map(|(&x, &y)| tissue_ecs::geometry::wall_distance(x, y, 12.0))
            .fold(f64::INFINITY, f64::min);
    assert!(closest >= 0.18 - 1e-12, "{closest}");
    assert_eq!(c.ring_start.len(), 31);
}
