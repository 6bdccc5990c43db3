//! The bridge's samples sealed with the shared key ([`crate::commands::zenoh_key`]), so that only a
//! holder of the key can read them and a sample nobody with the key sent is refused.
//!
//! A sealed sample on key expression `K` is
//!
//! | bytes | content |
//! |---|---|
//! | 1 | [`SEAL_VERSION`] |
//! | 24 | the nonce: random for every sample (XChaCha20's 192-bit nonce: random nonces do not collide in any realistic number of samples) |
//! | rest | XChaCha20-Poly1305 ciphertext of the plaintext, then its 16-byte tag; associated data: `K` as UTF-8 |
//!
//! The associated data binds a sample to its key expression: a sealed estimate put again on
//! `.../result`, or one pipeline's sample on another pipeline's key, does not open. The
//! plaintext is the JSON of an [`Envelope`]: the bridge's run id and start, a sequence
//! number, and the topic's own JSON as `body`.
//!
//! Replays (a sample recorded earlier and put again, sealed with the right key) are refused
//! by [`Opener`] with these rules:
//! - A run is one pipeline run as one bridge saw it: a random 128-bit id and the bridge's
//!   wall-clock time when it began waiting for that run (`run_started_unix_ms`). The
//!   sequence number counts every sample the bridge sealed in that run, from 1.
//! - The opener follows one run. A sample of the run it follows is taken only when its
//!   sequence number is above the last one taken on that key expression (a repeated or older
//!   sample is a replay; gaps are samples Zenoh dropped).
//! - A sample of another run is taken only when that run started later than the one followed
//!   (a newer run of the pipeline, or a restarted bridge): the opener then follows it. A sample
//!   of a run that started earlier, or at the same millisecond, is a replay of an older run.
//! - The first run an opener sees is taken as it comes: an opener that starts while nothing is
//!   live can be shown a whole earlier run replayed by someone who recorded it (what that
//!   costs is written in docs/src/bridge-security.md).

use std::collections::HashMap;
use std::fmt;
use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::{anyhow, Context, Result};
use chacha20poly1305::aead::common::Generate;
use chacha20poly1305::aead::{Aead, KeyInit, Payload};
use chacha20poly1305::{XChaCha20Poly1305, XNonce};
use serde::{Deserialize, Serialize};

use crate::service::bridge::key::ZenohKey;

/// First byte of a sealed sample: the layout above.
pub const SEAL_VERSION: u8 = 1;
/// Length of the nonce, bytes.
const NONCE_BYTES: usize = 24;
/// Length of the Poly1305 tag, bytes.
const TAG_BYTES: usize = 16;
/// Length of a run id, bytes (random: two runs never share one).
const RUN_ID_BYTES: usize = 16;

/// What a sealed sample's plaintext holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Envelope<T> {
    /// The run's id, 32 hex digits.
    pub run: String,
    /// When the bridge began this run, ms since the Unix epoch by its clock.
    pub run_started_unix_ms: u64,
    /// The sample's number in its run, from 1.
    pub seq: u64,
    /// What the topic carries (see [`crate::service::bridge`]).
    pub body: T,
}

/// Why a sample was refused.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Refusal {
    /// Not a sealed sample: too short, or of another layout version.
    NotSealed,
    /// It does not open: sealed with another key, changed on the way, or sealed for another
    /// key expression.
    NotAuthentic,
    /// It opened but holds no envelope (only a holder of the key can send one: another
    /// version of sinscal).
    NotAnEnvelope(String),
    /// Sealed with the key, but of a run that started no later than the one followed.
    OlderRun,
    /// Sealed with the key, of the run followed, but not newer than its last sample there.
    Replayed,
}

impl Refusal {
    /// True for a sample sealed with the key that was refused as a replay.
    pub fn is_replay(&self) -> bool {
        matches!(self, Refusal::OlderRun | Refusal::Replayed)
    }
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Refusal::NotSealed => write!(f, "not a sealed sample (too short, or not layout version {SEAL_VERSION})"),
            Refusal::NotAuthentic => f.write_str("it does not open with the key (another key, changed on the way, or sealed for another key expression)"),
            Refusal::NotAnEnvelope(error) => write!(f, "it opened but is not what sinscal-bridge seals ({error}): another version of sinscal?"),
            Refusal::OlderRun => f.write_str("a sample of an older run than the one shown (a replay)"),
            Refusal::Replayed => f.write_str("a sample not newer than the last one taken on its key (a replay)"),
        }
    }
}

/// The cipher of `key`.
fn cipher(key: &ZenohKey) -> XChaCha20Poly1305 {
    XChaCha20Poly1305::new(key.bytes().into())
}

/// Now, ms since the Unix epoch (0 for a clock set before it).
fn unix_ms_now() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |since| u64::try_from(since.as_millis()).unwrap_or(u64::MAX))
}

/// Seals the bridge's samples: one per put, numbered in its run.
pub struct Sealer {
    cipher: XChaCha20Poly1305,
    run: String,
    run_started_unix_ms: u64,
    seq: u64,
}

impl Sealer {
    /// A sealer with `key`, its first run begun.
    pub fn new(key: &ZenohKey) -> Result<Self> {
        let mut sealer = Sealer { cipher: cipher(key), run: String::new(), run_started_unix_ms: 0, seq: 0 };
        sealer.new_run()?;
        Ok(sealer)
    }

    /// Begins a new run: a new random id, started now, numbered from 1 again.
    pub fn new_run(&mut self) -> Result<()> {
        let id = <[u8; RUN_ID_BYTES]>::try_generate().map_err(|e| anyhow!("the system's random source failed: {e}"))?;
        self.run = hex::encode(id);
        // A later run of the same bridge always starts later, even within one millisecond
        // or if the clock steps back a little.
        self.run_started_unix_ms = unix_ms_now().max(self.run_started_unix_ms + 1);
        self.seq = 0;
        Ok(())
    }

    /// The id of the current run.
    pub fn run(&self) -> &str {
        &self.run
    }

    /// `body`'s JSON in an envelope of the current run, sealed for `key_expr`.
    pub fn seal<T: Serialize>(&mut self, key_expr: &str, body: &T) -> Result<Vec<u8>> {
        self.seq += 1;
        let envelope = Envelope { run: self.run.clone(), run_started_unix_ms: self.run_started_unix_ms, seq: self.seq, body };
        let plaintext = serde_json::to_vec(&envelope).context("encoding a sample")?;
        let nonce = XNonce::try_generate().map_err(|e| anyhow!("the system's random source failed: {e}"))?;
        let sealed = self.cipher.encrypt(&nonce, Payload { msg: &plaintext, aad: key_expr.as_bytes() }).map_err(|_| anyhow!("sealing a sample for {key_expr} failed"))?;
        let mut payload = Vec::with_capacity(1 + NONCE_BYTES + sealed.len());
        payload.push(SEAL_VERSION);
        payload.extend_from_slice(&nonce);
        payload.extend_from_slice(&sealed);
        Ok(payload)
    }
}

/// The run an [`Opener`] follows.
struct Followed {
    run: String,
    started_unix_ms: u64,
    /// The last sequence number taken, per key expression.
    last_seq: HashMap<String, u64>,
}

/// A sample that opened and is new.
#[derive(Debug)]
pub struct Opened {
    /// The topic's JSON.
    pub body: serde_json::Value,
    /// True when this sample begins a run other than the one followed until now.
    pub new_run: bool,
}

/// Opens sealed samples and refuses replays (the rules are in the module documentation).
pub struct Opener {
    cipher: XChaCha20Poly1305,
    followed: Option<Followed>,
}

impl Opener {
    /// An opener with `key`, following no run yet.
    pub fn new(key: &ZenohKey) -> Self {
        Opener { cipher: cipher(key), followed: None }
    }

    /// The sample `payload` received on `key_expr`, or why it is refused (a refused sample
    /// changes nothing).
    pub fn open(&mut self, key_expr: &str, payload: &[u8]) -> std::result::Result<Opened, Refusal> {
        if payload.len() < 1 + NONCE_BYTES + TAG_BYTES || payload[0] != SEAL_VERSION {
            return Err(Refusal::NotSealed);
        }
        let (nonce, sealed) = payload[1..].split_at(NONCE_BYTES);
        let nonce = XNonce::try_from(nonce).map_err(|_| Refusal::NotSealed)?;
        let plaintext = self.cipher.decrypt(&nonce, Payload { msg: sealed, aad: key_expr.as_bytes() }).map_err(|_| Refusal::NotAuthentic)?;
        let envelope: Envelope<serde_json::Value> = serde_json::from_slice(&plaintext).map_err(|e| Refusal::NotAnEnvelope(e.to_string()))?;
        let new_run = match &self.followed {
            Some(followed) if followed.run == envelope.run => {
                if followed.last_seq.get(key_expr).is_some_and(|last| envelope.seq <= *last) {
                    return Err(Refusal::Replayed);
                }
                false
            }
            Some(followed) if envelope.run_started_unix_ms <= followed.started_unix_ms => return Err(Refusal::OlderRun),
            Some(_) => true,
            None => false,
        };
        let followed = match self.followed.take() {
            Some(followed) if followed.run == envelope.run => followed,
            _ => Followed { run: envelope.run, started_unix_ms: envelope.run_started_unix_ms, last_seq: HashMap::new() },
        };
        let followed = self.followed.insert(followed);
        followed.last_seq.insert(key_expr.to_owned(), envelope.seq);
        Ok(Opened { body: envelope.body, new_run })
    }
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    const ESTIMATE: &str = "sinscal/p1/estimate";
    const RESULT: &str = "sinscal/p1/result";

    fn key(byte: u8) -> ZenohKey {
        ZenohKey::from_bytes([byte; crate::service::bridge::key::KEY_BYTES])
    }

    #[test]
    fn a_sealed_sample_opens_with_the_key_and_its_key_expression_and_hides_its_text() {
        let mut sealer = Sealer::new(&key(1)).unwrap();
        let body = json!({"estimate": [1.5, 2.5], "name": "Bg_x"});
        let payload = sealer.seal(ESTIMATE, &body).unwrap();
        assert!(!String::from_utf8_lossy(&payload).contains("Bg_x"), "the plaintext shows");
        let opened = Opener::new(&key(1)).open(ESTIMATE, &payload).unwrap();
        assert_eq!(opened.body, body);
        assert!(!opened.new_run);
        assert_ne!(sealer.seal(ESTIMATE, &body).unwrap()[1..1 + NONCE_BYTES], payload[1..1 + NONCE_BYTES], "a nonce was used twice");
    }

    #[test]
    fn a_changed_byte_another_key_or_another_key_expression_is_refused() {
        let mut sealer = Sealer::new(&key(1)).unwrap();
        let payload = sealer.seal(ESTIMATE, &json!({"completed": true})).unwrap();
        for at in [0, 1, NONCE_BYTES + 1, payload.len() / 2, payload.len() - 1] {
            let mut tampered = payload.clone();
            tampered[at] ^= 0x01;
            let refusal = Opener::new(&key(1)).open(ESTIMATE, &tampered).unwrap_err();
            assert!(matches!(refusal, Refusal::NotAuthentic | Refusal::NotSealed), "byte {at}: {refusal:?}");
        }
        assert_eq!(Opener::new(&key(2)).open(ESTIMATE, &payload).unwrap_err(), Refusal::NotAuthentic);
        assert_eq!(Opener::new(&key(1)).open(RESULT, &payload).unwrap_err(), Refusal::NotAuthentic, "an estimate opened as a result");
        assert_eq!(Opener::new(&key(1)).open(RESULT, br#"{"completed": true}"#).unwrap_err(), Refusal::NotSealed);
        assert_eq!(Opener::new(&key(1)).open(RESULT, &payload[..1 + NONCE_BYTES + TAG_BYTES - 1]).unwrap_err(), Refusal::NotSealed);
    }

    #[test]
    fn an_older_sample_of_the_run_or_a_sample_of_an_older_run_is_refused_as_a_replay() {
        let mut sealer = Sealer::new(&key(1)).unwrap();
        let old_result = sealer.seal(RESULT, &json!({"completed": true})).unwrap();
        sealer.new_run().unwrap();
        let (first, second) = (sealer.seal(ESTIMATE, &json!(1)).unwrap(), sealer.seal(ESTIMATE, &json!(2)).unwrap());
        let mut opener = Opener::new(&key(1));
        assert_eq!(opener.open(ESTIMATE, &second).unwrap().body, json!(2));
        assert_eq!(opener.open(ESTIMATE, &first).unwrap_err(), Refusal::Replayed, "an older estimate of the run taken");
        assert_eq!(opener.open(ESTIMATE, &second).unwrap_err(), Refusal::Replayed, "the same estimate taken twice");
        assert_eq!(opener.open(RESULT, &old_result).unwrap_err(), Refusal::OlderRun, "the result of an earlier run taken");
        // Numbers are per key expression: a result sealed before the last estimate still opens.
        let mut other = Opener::new(&key(1));
        let result = sealer.seal(RESULT, &json!({"completed": true})).unwrap();
        let estimate = sealer.seal(ESTIMATE, &json!(3)).unwrap();
        assert!(other.open(ESTIMATE, &estimate).is_ok());
        assert!(other.open(RESULT, &result).is_ok());
        // A newer run replaces the one followed.
        sealer.new_run().unwrap();
        let newer = sealer.seal(ESTIMATE, &json!(4)).unwrap();
        assert!(opener.open(ESTIMATE, &newer).unwrap().new_run);
        assert_eq!(opener.open(ESTIMATE, &second).unwrap_err(), Refusal::OlderRun);
        assert!(Refusal::OlderRun.is_replay() && !Refusal::NotAuthentic.is_replay());
    }
}
