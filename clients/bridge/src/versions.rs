//! Many stacks, one learner. Each stack's rallyd numbers its policies itself, so a push to
//! every stack (`remote = "*"`) comes back with as many versions as there are stacks.
//! The learner's bridge answers the learner with one version of its own per push and
//! maps each stack's version to it, and an episode from a stack comes into the learner's
//! domain with the learner's version: `rally learn --online` keeps using only the
//! episodes played with the policy it pushed last, whichever stack played them. An
//! episode of a version the learner did not push (pushed by someone else, or before the
//! learner came) comes in as version 0, which no push has.

use std::collections::HashMap;

#[derive(Debug, Default)]
pub struct Versions {
    /// Off for one remote stack: its versions are the learner's.
    many: bool,
    last: u64,
    of_stack: HashMap<(String, u64), u64>,
}

impl Versions {
    pub fn new(many: bool) -> Self {
        Self {
            many,
            ..Self::default()
        }
    }

    pub fn many(&self) -> bool {
        self.many
    }

    /// A push every stack accepted, as (stack, its version): the learner's new version.
    pub fn accepted(&mut self, stacks: &[(String, u64)]) -> u64 {
        self.last += 1;
        for (stack, version) in stacks {
            self.of_stack.insert((stack.clone(), *version), self.last);
        }
        self.last
    }

    /// The learner's last version (0 before its first push).
    pub fn last(&self) -> u64 {
        self.last
    }

    /// `stack`'s `version` as the learner knows it.
    pub fn local(&self, stack: &str, version: u64) -> u64 {
        if !self.many {
            return version;
        }
        self.of_stack
            .get(&(stack.to_owned(), version))
            .copied()
            .unwrap_or(0)
    }
}

/// The stack a key `rally/<stack>/…` belongs to.
pub fn stack_of(key: &str) -> &str {
    key.split('/').nth(1).unwrap_or("")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_stacks_version_maps_to_the_push_it_came_from() {
        let mut versions = Versions::new(true);
        assert_eq!(versions.local("wam1", 1), 0, "the stack's own first policy");
        let first = versions.accepted(&[("wam1".into(), 2), ("wam2".into(), 7)]);
        let second = versions.accepted(&[("wam1".into(), 3), ("wam2".into(), 8)]);
        assert_eq!((first, second), (1, 2));
        assert_eq!(versions.local("wam1", 2), 1);
        assert_eq!(versions.local("wam2", 7), 1);
        assert_eq!(versions.local("wam2", 8), 2);
        assert_eq!(
            versions.local("wam2", 2),
            0,
            "wam2 never ran wam1's version 2"
        );
        assert_eq!(Versions::new(false).local("wam", 5), 5);
        assert_eq!(stack_of("rally/wam2/daemon/episodes"), "wam2");
    }
}
