//! The stored form of the records, the same in every database: CBOR of the core records'
//! serde form with its encoding's version, and the upgrades of older versions.

use super::{RunEnd, RunId, RunRow, RunStatus, StoreError};
use reasonable_supervisor::Mode;

/// Bumped when the tables change; an older database is migrated at open, a newer one refused.
/// 1: the first; 2: every stored record carries its encoding's version (`events.v`,
/// `runs.summary_v`); 3: a run's overrides (`runs.overrides`, JSON `[[key, value], ...]`);
/// 4: runs queued and run by replicas (`runs.owner`, `runs.cancel_requested`, `replicas`).
pub(super) const SCHEMA_VERSION: i64 = 4;

/// The version of the record encoding this build writes: CBOR of the core records' serde
/// form (`reasonable-supervisor::records`, `RunEnd`). A build reads every version up to its
/// own, so an older database stays readable (`tests/data/store/v1.db` is kept to prove it);
/// when the records change shape, this is bumped and the old shape gets an upgrade here.
/// 1: statuses as free text (`"invalid_request: <why>"`); 2: statuses are enums, a refused
/// replan's reason is `planner.detail`; 3: a step records every agent (`agents`), not one
/// VRU's position (`vru_x_m`, `vru_y_m`).
pub(super) const RECORD_VERSION: i64 = 4;

pub(super) fn corrupt(what: &str, e: impl std::fmt::Display) -> StoreError {
    StoreError::Corrupt(format!("{what}: {e}"))
}

/// The `runs` columns a [`RawRun`] is read from, in its order.
pub(super) const RUN_COLUMNS: &str = "id, status, mode, pace, created_ms, updated_ms, scenario_name, \
    scenario_file, default_stakeholders, stakeholders, dt_s, last_seq, steps, replans, \
    last_t_s, summary, detail, summary_v, owner";

/// A `runs` row as a database returns it, before its text columns are decoded.
pub(super) struct RawRun {
    pub(super) id: i64,
    pub(super) status: String,
    pub(super) mode: String,
    pub(super) pace: String,
    pub(super) created_ms: i64,
    pub(super) updated_ms: i64,
    pub(super) scenario_name: String,
    pub(super) scenario_file: String,
    pub(super) default_stakeholders: bool,
    pub(super) stakeholders: String,
    pub(super) dt_s: f64,
    pub(super) last_seq: i64,
    pub(super) steps: i64,
    pub(super) replans: i64,
    pub(super) last_t_s: Option<f64>,
    pub(super) summary: Option<Vec<u8>>,
    pub(super) detail: Option<String>,
    pub(super) summary_v: Option<i64>,
    pub(super) owner: Option<String>,
}

impl RawRun {
    pub(super) fn into_row(self) -> Result<RunRow, StoreError> {
        let status =
            RunStatus::parse(&self.status).ok_or_else(|| corrupt("run status", &self.status))?;
        let mode = Mode::parse(&self.mode).ok_or_else(|| corrupt("run mode", &self.mode))?;
        Ok(RunRow {
            id: self.id as RunId,
            status,
            mode,
            pace: self.pace,
            created_ms: self.created_ms,
            updated_ms: self.updated_ms,
            scenario_name: self.scenario_name,
            scenario_file: self.scenario_file,
            default_stakeholders: self.default_stakeholders,
            stakeholders: serde_json::from_str(&self.stakeholders)
                .map_err(|e| corrupt("stakeholder names", e))?,
            dt_s: self.dt_s,
            last_seq: self.last_seq as u64,
            steps: self.steps as u64,
            replans: self.replans as u64,
            last_t_s: self.last_t_s,
            summary: self
                .summary
                .as_deref()
                .map(|s| decode(self.summary_v.unwrap_or(1), s, "summary"))
                .transpose()?,
            detail: self.detail,
            replica: self.owner,
        })
    }
}

/// The end of a run cut off by its process's death: found at the next start
/// (`owner_and_lease: None`), or by another replica once `owner` had given no sign of life
/// for the lease (ms).
pub(super) fn crash_end(owner_and_lease: Option<(&str, i64)>) -> RunEnd {
    let detail = match owner_and_lease {
        None => "the server stopped before the run ended (a crash or a kill); the records up \
                 to that point are kept"
            .to_owned(),
        Some((owner, lease_ms)) => format!(
            "the replica that ran it ({owner}) stopped answering (no heartbeat for {} s); \
             the records up to that point are kept",
            lease_ms / 1000
        ),
    };
    RunEnd {
        status: RunStatus::Interrupted,
        summary: None,
        detail: Some(detail),
    }
}

/// The end of a run cancelled before any replica took it.
pub(super) fn cancelled_end() -> RunEnd {
    RunEnd {
        status: RunStatus::Cancelled,
        summary: None,
        detail: Some("cancelled by a client while queued".to_owned()),
    }
}

pub(super) fn encode<T: serde::Serialize>(value: &T, what: &str) -> Result<Vec<u8>, StoreError> {
    let mut out = Vec::new();
    ciborium::into_writer(value, &mut out).map_err(|e| corrupt(what, e))?;
    Ok(out)
}

/// Decodes a record stored with encoding version `v`.
pub(super) fn decode<T: serde::de::DeserializeOwned>(
    v: i64,
    data: &[u8],
    what: &str,
) -> Result<T, StoreError> {
    match v {
        RECORD_VERSION => ciborium::from_reader(data).map_err(|e| corrupt(what, e)),
        1..=3 => {
            let mut value: ciborium::Value =
                ciborium::from_reader(data).map_err(|e| corrupt(what, e))?;
            if v == 1 {
                upgrade_v1(&mut value);
            }
            if v <= 2 {
                upgrade_v2(&mut value);
            }
            upgrade_v3(&mut value);
            value.deserialized().map_err(|e| corrupt(what, e))
        }
        other => Err(StoreError::Corrupt(format!(
            "{what}: stored with record version {other}; this build reads up to \
             {RECORD_VERSION} (a newer build wrote it)"
        ))),
    }
}

/// A version-1 record in today's shape. Version 1 wrote a refused replan's status as
/// `"invalid_request: <why>"`; today that is `status: "invalid_request"` and `detail`.
/// Everything else version 1 wrote reads unchanged (its other status strings are the enums'
/// names).
fn upgrade_v1(record: &mut ciborium::Value) {
    use ciborium::Value;
    let Value::Map(fields) = record else {
        return;
    };
    let Some((_, Value::Map(planner))) = fields
        .iter_mut()
        .find(|(k, _)| k.as_text() == Some("planner"))
    else {
        return;
    };
    let mut why = None;
    for (k, v) in planner.iter_mut() {
        if k.as_text() == Some("status")
            && let Value::Text(t) = v
            && let Some(reason) = t.strip_prefix("invalid_request: ")
        {
            why = Some(reason.to_owned());
            *v = Value::Text("invalid_request".to_owned());
        }
    }
    if let Some(why) = why {
        planner.push((Value::Text("detail".to_owned()), Value::Text(why)));
    }
}

/// A version-2 record in version 3's shape: a step's one VRU (`vru_x_m`, `vru_y_m`) becomes
/// its one agent, `c1`, a cyclist (what every such run held), heading and speed unknown.
fn upgrade_v2(record: &mut ciborium::Value) {
    use ciborium::Value;
    let Value::Map(fields) = record else {
        return;
    };
    let take = |fields: &mut Vec<(Value, Value)>, key: &str| {
        let i = fields.iter().position(|(k, _)| k.as_text() == Some(key))?;
        Some(fields.remove(i).1)
    };
    let (Some(x), Some(y)) = (take(fields, "vru_x_m"), take(fields, "vru_y_m")) else {
        return;
    };
    let text = |s: &str| Value::Text(s.to_owned());
    let agent = Value::Map(vec![
        (text("id"), text("c1")),
        (text("kind"), text("cyclist")),
        (text("x_m"), x),
        (text("y_m"), y),
        (text("heading_rad"), Value::Float(f64::NAN)),
        (text("speed_mps"), Value::Float(f64::NAN)),
    ]);
    fields.push((text("agents"), Value::Array(vec![agent])));
}

/// A version-3 record in version 4's shape: a summary's `min_distance_to_vru_m` (between the
/// reference points, the only distance then measured) becomes agent `c1`'s
/// `min_ref_distance_m`, its body clearances unknown (`None`); the ego measures version 4
/// added are unknown (NaN), and there were no lane changes. A step's signals about its one
/// VRU become its agent's under today's names (`vru_distance` is `ref_distance`, `vru_gap`
/// `ref_gap`, `vru_speed` `agent_speed`; its heading gives `same_direction`, `oncoming`,
/// `crossing`); the others of that time (`behind_vru`, `vru_lateral_distance`) have no
/// counterpart and are dropped.
fn upgrade_v3(record: &mut ciborium::Value) {
    use ciborium::Value;
    let Value::Map(fields) = record else {
        return;
    };
    upgrade_v3_step(fields);
    let Some(i) = fields
        .iter()
        .position(|(k, _)| k.as_text() == Some("min_distance_to_vru_m"))
    else {
        return;
    };
    let (_, distance) = fields.remove(i);
    let text = |s: &str| Value::Text(s.to_owned());
    let agent = Value::Map(vec![
        (text("id"), text("c1")),
        (text("kind"), text("cyclist")),
        (text("min_clearance_m"), Value::Null),
        (text("min_clearance_t_s"), Value::Null),
        (text("ego_speed_at_min_clearance_mps"), Value::Null),
        (text("min_clearance_alongside_m"), Value::Null),
        (text("min_ref_distance_m"), distance),
        (text("min_ttc_s"), Value::Null),
    ]);
    for key in [
        "time_in_oncoming_lane_s",
        "max_lateral_accel_mps2",
        "max_jerk_mps3",
    ] {
        fields.push((text(key), Value::Float(f64::NAN)));
    }
    fields.push((text("lane_changes"), Value::Integer(0.into())));
    fields.push((text("agents"), Value::Array(vec![agent])));
}

fn upgrade_v3_step(fields: &mut [(ciborium::Value, ciborium::Value)]) {
    use ciborium::Value;
    const RENAMED: [(&str, Option<&str>); 5] = [
        ("vru_distance", Some("ref_distance")),
        ("vru_gap", Some("ref_gap")),
        ("vru_speed", Some("agent_speed")),
        ("behind_vru", None),
        ("vru_lateral_distance", None),
    ];
    let mut moved = Vec::new();
    for (k, v) in fields.iter_mut() {
        if k.as_text() == Some("signals")
            && let Value::Map(signals) = v
        {
            signals.retain(|(name, value)| {
                let Some((_, today)) = RENAMED.iter().find(|(old, _)| name.as_text() == Some(old))
                else {
                    return true;
                };
                if let Some(today) = today {
                    moved.push((Value::Text((*today).to_owned()), value.clone()));
                }
                false
            });
        }
    }
    if moved.is_empty() {
        return;
    }
    for (k, v) in fields.iter_mut() {
        if k.as_text() == Some("agents")
            && let Value::Array(agents) = v
            && let Some(Value::Map(agent)) = agents.first_mut()
        {
            // Today's stakeholders ask which way an agent heads; where these records hold the
            // VRU's heading (version 3) and the road ran along +y, the relation follows from
            // it as it does today (within 45 degrees of the traffic's direction); where they
            // do not (version 2), it stays unknown.
            let heading = agent.iter().find_map(|(k, v)| match (k.as_text(), v) {
                (Some("heading_rad"), Value::Float(h)) => Some(*h),
                _ => None,
            });
            if let Some(h) = heading.filter(|h| h.is_finite()) {
                let along = h.sin();
                let flag = |b: bool| Value::Float(if b { 1.0 } else { 0.0 });
                let limit = std::f64::consts::FRAC_1_SQRT_2;
                for (name, value) in [
                    ("same_direction", along > limit),
                    ("oncoming", along < -limit),
                    ("crossing", along.abs() <= limit),
                ] {
                    moved.push((Value::Text(name.to_owned()), flag(value)));
                }
            }
            agent.retain(|(k, _)| k.as_text() != Some("signals"));
            agent.push((Value::Text("signals".to_owned()), Value::Map(moved)));
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use reasonable_dsl::{Vocabulary, compile};
    use reasonable_episode::defaults;
    use reasonable_episode::episode::Episode;
    use reasonable_episode::records::{ReplanRecord, ReplanStatus};

    /// The paper's first replan, as version 1 wrote it had the planner refused the request.
    fn refused_replan_v1() -> (ReplanRecord, Vec<u8>) {
        let program = compile(&defaults::stakeholder_sources(), &Vocabulary::standard())
            .program
            .unwrap();
        let mut episode = Episode::new(
            defaults::scenario().unwrap(),
            Some(program),
            Mode::Supervised,
        )
        .unwrap();
        let mut replan = std::iter::from_fn(|| episode.step())
            .find_map(|o| o.replan)
            .unwrap();
        replan.planner.status = ReplanStatus::InvalidRequest;
        replan.planner.detail = Some("start_speed_mps = -1 cannot be timed".to_owned());
        // Version 1: the reason inside the status text, no `detail`.
        let mut value = ciborium::Value::serialized(&replan).unwrap();
        if let ciborium::Value::Map(fields) = &mut value
            && let Some((_, ciborium::Value::Map(planner))) = fields
                .iter_mut()
                .find(|(k, _)| k.as_text() == Some("planner"))
        {
            planner.retain(|(k, _)| k.as_text() != Some("detail"));
            for (k, v) in planner.iter_mut() {
                if k.as_text() == Some("status") {
                    *v = ciborium::Value::Text(
                        "invalid_request: start_speed_mps = -1 cannot be timed".to_owned(),
                    );
                }
            }
        }
        let mut v1 = Vec::new();
        ciborium::into_writer(&value, &mut v1).unwrap();
        (replan, v1)
    }

    #[test]
    fn a_version_1_refused_replan_reads_with_its_reason_as_detail() {
        let (expected, v1) = refused_replan_v1();
        let read: ReplanRecord = decode(1, &v1, "replan record").unwrap();
        assert_eq!(read, expected);
        // The same bytes are not today's encoding, which has the reason apart.
        assert!(decode::<ReplanRecord>(RECORD_VERSION, &v1, "replan record").is_err());
        let today = encode(&expected, "replan record").unwrap();
        assert_eq!(
            decode::<ReplanRecord>(RECORD_VERSION, &today, "replan record").unwrap(),
            expected
        );
        assert!(decode::<ReplanRecord>(RECORD_VERSION + 1, &today, "replan record").is_err());
    }
}
