//! An agent's departures from an experiment's config (`[agent.KIND]` in an experiment file):
//! its own `[gp]` and `[search]` keys. The strongest baseline is each method at the setting
//! chosen for it on validation seeds — the fitted GP's best β is 4, CPP's 1–2
//! (docs/results/studies/faithful-fitted.md) — so one protocol must be able to run them side
//! by side, each at its own.

use crate::agent::AgentKind;
use crate::config::Config;
use std::collections::BTreeMap;

/// The sections an agent may set for itself: the ones a decision reads. Everything that shapes
/// the data, the network or the count (`training`, `network`, `render`, `protocol`) is the
/// experiment's, shared by every row of its table.
const AGENT_SECTIONS: &[&str] = &["gp", "search"];

/// `[agent.KIND]` tables by agent.
pub type AgentRecipes = BTreeMap<AgentKind, toml::Table>;

/// The config `agent` runs under: `config` with its table deep-merged on top (a nested table
/// such as `[agent.cpp-fitted.gp.fit]` sets only its own keys), validated as a whole. CPP's table
/// is NN-only's and CPP-T's too: the three are read off one session.
pub fn agent_config(config: &Config, recipes: &AgentRecipes, agent: AgentKind) -> Result<Config, String> {
    let Some(table) = recipes.get(&session_owner(agent)) else {
        return Ok(config.clone());
    };
    let c = crate::config::with_keys(config, table).map_err(|e| format!("[agent.{}]: {e}", agent.name()))?;
    c.validate().map_err(|e| format!("[agent.{}]: {e}", agent.name()))?;
    Ok(c)
}

/// Rejects what a file cannot mean: a section outside [`AGENT_SECTIONS`], a table for NN-only
/// or CPP-T (set CPP's), a key the config does not have or a value it refuses.
pub fn validate(config: &Config, recipes: &AgentRecipes) -> Result<(), String> {
    for (&agent, table) in recipes {
        if session_owner(agent) != agent {
            return Err(format!("[agent.{}]: NN-only and CPP-T are read off CPP's session; set [agent.cpp]", agent.name()));
        }
        if let Some(key) = table.keys().find(|k| !AGENT_SECTIONS.contains(&k.as_str())) {
            return Err(format!("[agent.{}.{key}]: an agent may set only its own {}", agent.name(), AGENT_SECTIONS.join(" and ")));
        }
        agent_config(config, recipes, agent)?;
    }
    Ok(())
}

/// The agent whose session `agent`'s outcomes come from.
fn session_owner(agent: AgentKind) -> AgentKind {
    match agent {
        AgentKind::NnOnly | AgentKind::CppT => AgentKind::Cpp,
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn recipes(text: &str) -> AgentRecipes {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn an_agent_sets_its_own_keys_and_leaves_the_rest() {
        let mut base = Config::default();
        base.gp.fit.nonnegative_offset = true;
        let r = recipes("[gp-ucb-fitted.gp]\nbeta = 4.0\n[cpp-fitted.gp.fit]\nfloor_follows_weight = true\n");
        validate(&base, &r).unwrap();
        let fitted = agent_config(&base, &r, AgentKind::GpUcbFitted).unwrap();
        assert_eq!(fitted.gp.beta, 4.0);
        assert_eq!(Config { gp: base.gp.clone(), ..fitted.clone() }, base, "only its β moved");
        let cpp = agent_config(&base, &r, AgentKind::CppFitted).unwrap();
        assert!(cpp.gp.fit.floor_follows_weight && cpp.gp.fit.nonnegative_offset, "a nested table merges key by key");
        assert_eq!(cpp.gp.beta, base.gp.beta);
        assert_eq!(agent_config(&base, &r, AgentKind::Pibo).unwrap(), base, "an agent without a table runs the experiment's");
    }

    #[test]
    fn cpp_sets_its_family_and_nothing_else_is_accepted() {
        let base = Config::default();
        let r = recipes("[cpp.gp]\nbeta = 1.0\n");
        for agent in [AgentKind::Cpp, AgentKind::NnOnly, AgentKind::CppT] {
            assert_eq!(agent_config(&base, &r, agent).unwrap().gp.beta, 1.0, "{agent:?}");
        }
        let refused = |text: &str| validate(&base, &recipes(text)).unwrap_err();
        assert!(refused("[nn-only.gp]\nbeta = 1.0\n").contains("set [agent.cpp]"));
        assert!(refused("[gp-ucb.training]\nepochs = 3\n").contains("only its own gp and search"));
        assert!(refused("[gp-ucb.gp]\nbeta = -1.0\n").contains("gp.beta"));
        assert!(refused("[gp-ucb.gp]\nbetta = 1.0\n").contains("betta"));
        assert!(toml::from_str::<AgentRecipes>("[gp-ucb-fited.gp]\nbeta = 1.0\n").is_err(), "an unknown agent");
    }
}
