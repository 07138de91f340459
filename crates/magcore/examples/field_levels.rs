//! σ and 1/e length of |B| and of each world component along the corridors, at the walks'
//! hand height, for every synthetic building and every field level; then, for one
//! building, what each source adds on its own. Prints markdown tables (the "Field levels"
//! section of docs/synthetic-buildings.md).
//!
//! ```text
//! cargo run --release -p magcore --example field_levels
//! ```
use magcore::synth::{
    CorridorStats, FieldLevel, Preset, SeriesStats, SynthConfig, along_corridors, generate,
};

/// The statistics of `cfg`'s building and field at the walks' hand height (the field and
/// building are those of `generate(cfg, seed)`: the walks draw from other streams).
fn stats(mut cfg: SynthConfig, seed: u64) -> magcore::Result<(CorridorStats, usize)> {
    cfg.walks = 1;
    cfg.walk_duration_s = [5.0, 5.0];
    cfg.survey = None;
    let data = generate(&cfg, seed)?;
    let st = along_corridors(&data.building, &data.field, cfg.walk.z_hand_m)?;
    Ok((st, data.field.dipoles().len()))
}

fn cell(s: &SeriesStats) -> String {
    match s.corr_len_m {
        Some(l) => format!("{:.1} / {:.2}", s.sd, l),
        None => format!("{:.1} / -", s.sd),
    }
}

fn main() -> magcore::Result<()> {
    let mut buildings: Vec<Preset> = Vec::new();
    for p in Preset::ALL {
        let twin = p.random_route_twin();
        if !buildings.contains(&twin) {
            buildings.push(twin);
        }
    }
    println!(
        "| building | level | mean \\|B\\| µT | \\|B\\| σ µT / 1/e m | east | north | up | dipoles |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for &p in &buildings {
        for level in FieldLevel::ALL {
            let mut cfg = p.config();
            level.apply(&mut cfg);
            let (st, dipoles) = stats(cfg, p.default_seed())?;
            println!(
                "| {} | {} | {:.1} | {} | {} | {} | {} | {} |",
                p.name(),
                level.name(),
                st.magnitude_ut.mean,
                cell(&st.magnitude_ut),
                cell(&st.east_ut),
                cell(&st.north_ut),
                cell(&st.up_ut),
                dipoles
            );
        }
    }
    // Each source of `cluttered` alone on top of `today`, in the medium building.
    let p = Preset::SimTalbot;
    let mut full = p.config();
    FieldLevel::Cluttered.apply(&mut full);
    let base = p.config();
    type Pick = fn(&mut SynthConfig, &SynthConfig);
    let sources: [(&str, Pick); 6] = [
        ("none (`today`)", |_, _| {}),
        ("door frames", |c, f| {
            c.field.doors = f.field.doors.clone();
            c.field.doors.steel_leaf_fraction = 0.0;
        }),
        ("door frames + steel leaves", |c, f| {
            c.field.doors = f.field.doors.clone()
        }),
        ("lockers", |c, f| c.field.lockers = f.field.lockers.clone()),
        ("cabinets", |c, f| {
            c.field.cabinets = f.field.cabinets.clone()
        }),
        ("cable trays", |c, f| {
            c.field.conduits = f.field.conduits.clone()
        }),
    ];
    let mut rebar: Vec<(String, Pick)> = vec![("rebar at 0.3 m (as measured)".into(), |c, f| {
        c.field.rebar = f.field.rebar.clone()
    })];
    rebar.push(("all of `cluttered`".into(), |c, f| *c = f.clone()));
    println!();
    println!(
        "| {} at hand height, `cluttered`'s source alone | mean \\|B\\| µT | \\|B\\| σ µT / 1/e m | east | north | up | dipoles |",
        p.name()
    );
    println!("|---|---|---|---|---|---|---|");
    let rows = sources
        .iter()
        .map(|(n, f)| (n.to_string(), *f))
        .chain(rebar);
    for (name, pick) in rows {
        let mut cfg = base.clone();
        pick(&mut cfg, &full);
        let (st, dipoles) = stats(cfg, p.default_seed())?;
        println!(
            "| {name} | {:.1} | {} | {} | {} | {} | {dipoles} |",
            st.magnitude_ut.mean,
            cell(&st.magnitude_ut),
            cell(&st.east_ut),
            cell(&st.north_ut),
            cell(&st.up_ut)
        );
    }
    Ok(())
}
