//! A command's answer when the bridge refuses it, in the answer's own type, so that the
//! asker sees a refusal exactly as it sees rallyd's rejection (`rally policy push` exits 3
//! either way); and the one answer of many stacks' answers.

use rally_ipc::messages::{EpisodeReport, PolicyAnswer, TargetAnswer, Telemetry};

use crate::versions::Versions;

/// What the bridge knows of rallyd, from its telemetry: what a refusal says keeps running.
#[derive(Clone, Copy, Debug, Default)]
pub struct Running {
    pub policy_version: u64,
    pub target: [f64; 2],
}

impl Running {
    pub fn from_telemetry(telemetry: &Telemetry) -> Self {
        Self {
            policy_version: telemetry.policy_version,
            target: telemetry.target,
        }
    }
}

/// Each stack's answer, or its bridge's error text.
pub type Answers<Res> = Vec<(String, Result<Res, String>)>;

pub trait Answer: Sized {
    /// Refused for `reason`, with what keeps running.
    fn refused(reason: &str, running: &Running) -> Self;
    /// The answer to the asker of the stacks' `answers`: taken if every stack took it.
    fn gather(answers: Answers<Self>, versions: &mut Versions, running: &Running) -> Self;
}

/// The stacks' refusals as one reason: `wam1: …; wam2: …`.
fn reasons<Res>(answers: &Answers<Res>, reason: impl Fn(&Res) -> Option<String>) -> String {
    let each: Vec<String> = answers
        .iter()
        .filter_map(|(stack, answer)| {
            let why = match answer {
                Ok(answer) => reason(answer)?,
                Err(text) => text.clone(),
            };
            Some(format!("{stack}: {why}"))
        })
        .collect();
    each.join("; ")
}

impl Answer for PolicyAnswer {
    fn refused(reason: &str, running: &Running) -> Self {
        PolicyAnswer::rejected(running.policy_version, reason)
    }

    fn gather(answers: Answers<Self>, versions: &mut Versions, running: &Running) -> Self {
        let Some((_, first)) = answers.first() else {
            return Self::refused("no stack answered in time", running);
        };
        if !versions.many() {
            return first
                .clone()
                .unwrap_or_else(|text| Self::refused(&text, running));
        }
        let taken: Vec<(String, u64)> = answers
            .iter()
            .filter_map(|(stack, a)| match a {
                Ok(a) if a.is_accepted() => Some((stack.clone(), a.version)),
                _ => None,
            })
            .collect();
        if taken.len() == answers.len() {
            PolicyAnswer::accepted(versions.accepted(&taken))
        } else {
            let why = reasons(&answers, |a| {
                (!a.is_accepted()).then(|| a.reason().to_owned())
            });
            PolicyAnswer::rejected(versions.last(), &why)
        }
    }
}

impl Answer for TargetAnswer {
    fn refused(reason: &str, running: &Running) -> Self {
        TargetAnswer::rejected(running.target, reason)
    }

    /// Taken if every stack took it; else refused with each refusing stack's reason.
    fn gather(answers: Answers<Self>, _: &mut Versions, running: &Running) -> Self {
        let Some((_, first)) = answers.first() else {
            return Self::refused("no stack answered in time", running);
        };
        let taken = |a: &Result<Self, String>| matches!(a, Ok(a) if a.is_accepted());
        if answers.len() == 1 || answers.iter().all(|(_, a)| taken(a)) {
            return first
                .clone()
                .unwrap_or_else(|text| Self::refused(&text, running));
        }
        let why = reasons(&answers, |a| {
            (!a.is_accepted()).then(|| a.reason().to_owned())
        });
        Self::refused(&why, running)
    }
}

/// A sample from another stack as this domain should see it: its policy version the
/// learner's (docs/bridge.md).
pub trait Retag {
    fn retag(&mut self, _stack: &str, _versions: &Versions) {}
}

impl Retag for EpisodeReport {
    fn retag(&mut self, stack: &str, versions: &Versions) {
        self.policy_version = versions.local(stack, self.policy_version);
    }
}

impl Retag for Telemetry {
    fn retag(&mut self, stack: &str, versions: &Versions) {
        self.policy_version = versions.local(stack, self.policy_version);
    }
}

impl Retag for rally_ipc::messages::BallObservation {}
