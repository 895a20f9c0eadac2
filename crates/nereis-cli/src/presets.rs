//! `nereis presets`: the substrate presets of `resistive-friction` and their parameters.

use nereis::friction::{ContactLaw, DirectionalLaw, Preset, StribeckParams};

use crate::CliError;

fn sides(law: &DirectionalLaw) -> Option<(StribeckParams, StribeckParams)> {
    match law {
        DirectionalLaw::General(g) => Some((g.positive, g.negative)),
        _ => None,
    }
}

fn params_json(p: &StribeckParams) -> serde_json::Value {
    serde_json::json!({ "mu": p.mu, "sigma": p.sigma, "c": p.c, "v_b": p.v_b })
}

fn describe(law: &DirectionalLaw) -> String {
    match law {
        DirectionalLaw::Viscous { c } => format!("viscous c = {c} kg/s"),
        DirectionalLaw::Coulomb { mu } => format!("coulomb mu = {mu}"),
        DirectionalLaw::General(g) => {
            let p = g.positive;
            let mut s = format!(
                "general mu = {}, sigma = {}, c = {} kg/s, v_b = {} m/s",
                p.mu, p.sigma, p.c, p.v_b
            );
            if g.negative != g.positive {
                s.push_str(" (other values for v < 0)");
            }
            s
        }
    }
}

/// Runs `nereis presets`.
pub fn run(json: bool) -> Result<(), CliError> {
    let mut all = Vec::new();
    for preset in Preset::ALL {
        let ContactLaw::Separable { tangential, normal } = preset.contact_law() else {
            continue;
        };
        let (ot, on) = preset.orientations();
        if json {
            let dir = |law: &DirectionalLaw, orientation| {
                let mut v = serde_json::json!({
                    "blades": format!("{orientation:?}").to_lowercase(),
                    "description": describe(law),
                });
                if let Some((p, n)) = sides(law) {
                    v["law"] = "general".into();
                    v["positive"] = params_json(&p);
                    v["negative"] = params_json(&n);
                }
                v
            };
            all.push(serde_json::json!({
                "name": preset.name(),
                "module": format!("{:?}", preset.module()),
                "mounting": format!("{:?}", preset.mounting()),
                "tangential": dir(&tangential, ot),
                "normal": dir(&normal, on),
            }));
        } else {
            outln!("{}", preset.name())?;
            outln!(
                "  {:?} contact module, mounted {} (Table I, fine sand)",
                preset.module(),
                format!("{:?}", preset.mounting()).to_lowercase()
            )?;
            outln!(
                "  tangential: {} (blades {} to the motion)",
                describe(&tangential),
                format!("{ot:?}").to_lowercase()
            )?;
            outln!(
                "  normal:     {} (blades {} to the motion)",
                describe(&normal),
                format!("{on:?}").to_lowercase()
            )?;
        }
    }
    if json {
        outln!("{}", serde_json::Value::Array(all))?;
    } else {
        outln!(
            "Use one in a scenario file as: [substrate] preset = \"{}\"",
            Preset::ALL[0].name()
        )?;
    }
    Ok(())
}
