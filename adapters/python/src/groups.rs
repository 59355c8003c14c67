//! The agent groups a PettingZoo env declares through its agent names: PettingZoo names agents
//! `<role>_<index>` (`speaker_0`, `walker_0` .. `walker_2`, `adversary_0`), and agents of one
//! role share their spaces, so the role is the group ([`macrpo_env::EnvSpec::groups`]).

use crate::{BridgeError, Result};
use macrpo_env::Space;

/// The group of agent `name`: the name without a trailing `_<digits>` (`walker_2` -> `walker`);
/// a name without such a suffix is its own group.
pub fn group_of_name(name: &str) -> &str {
    match name.rsplit_once('_') {
        Some((role, index)) if !role.is_empty() && !index.is_empty() && index.bytes().all(|b| b.is_ascii_digit()) => {
            role
        }
        _ => name,
    }
}

/// Each agent's group (same order as `agents`); an error naming the first two agents of one
/// group whose observation or action spaces differ.
pub fn groups_from_names(
    agents: &[String],
    observation_spaces: &[Space],
    action_spaces: &[Space],
) -> Result<Vec<String>> {
    let groups: Vec<String> = agents.iter().map(|a| group_of_name(a).to_string()).collect();
    for k in 0..agents.len() {
        let Some(first) = groups[..k].iter().position(|g| *g == groups[k]) else { continue };
        for (what, spaces) in [("observation", observation_spaces), ("action", action_spaces)] {
            if spaces.get(first) != spaces.get(k) {
                return Err(BridgeError::GroupSpaces {
                    group: groups[k].clone(),
                    first: agents[first].clone(),
                    second: agents[k].clone(),
                    what,
                });
            }
        }
    }
    Ok(groups)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_trailing_index_is_stripped_and_nothing_else() {
        assert_eq!(group_of_name("speaker_0"), "speaker");
        assert_eq!(group_of_name("walker_12"), "walker");
        assert_eq!(group_of_name("red_team_3"), "red_team");
        assert_eq!(group_of_name("agent"), "agent");
        assert_eq!(group_of_name("agent_"), "agent_");
        assert_eq!(group_of_name("_0"), "_0");
        assert_eq!(group_of_name("car_x1"), "car_x1");
    }

    #[test]
    fn groups_follow_the_prefixes_and_differing_spaces_name_both_agents() {
        let names: Vec<String> = ["speaker_0", "listener_0", "listener_1"].map(String::from).to_vec();
        let obs = vec![
            Space::uniform_box(3, -1.0, 1.0),
            Space::uniform_box(11, -1.0, 1.0),
            Space::uniform_box(11, -1.0, 1.0),
        ];
        let act = vec![Space::Discrete { n: 3 }, Space::Discrete { n: 5 }, Space::Discrete { n: 5 }];
        assert_eq!(groups_from_names(&names, &obs, &act).unwrap(), ["speaker", "listener", "listener"]);
        let mut odd = act.clone();
        odd[2] = Space::Discrete { n: 4 };
        let err = groups_from_names(&names, &obs, &odd).unwrap_err().to_string();
        assert_eq!(
            err,
            "agents listener_0 and listener_1 are both in group `listener` (their names without the trailing \
             `_<index>`) but have different action spaces"
        );
        let mut odd = obs;
        odd[2] = Space::uniform_box(11, -2.0, 1.0);
        let err = groups_from_names(&names, &odd, &act).unwrap_err().to_string();
        assert!(err.contains("listener_0 and listener_1") && err.contains("different observation spaces"), "{err}");
    }
}
