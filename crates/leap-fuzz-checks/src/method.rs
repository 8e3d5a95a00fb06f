//! Checks for leap-method's files: the ensemble weights JSON (plain and with
//! verdict and posterior) and the model bundle (`model.json` +
//! `model.safetensors`).

use std::path::Path;

use leap_method::{EnsembleWeights, LeapModel, TrustedWeights};

use crate::alloc::bounded;
use crate::scratch_path;

fn json_limit(len: usize) -> usize {
    (1 << 20) + 64 * len
}

/// Weights JSON, read as plain and as trusted weights: no panic; what is
/// accepted serialises, reads back and serialises to the same JSON.
pub fn weights_json(data: &[u8]) {
    let origin = Path::new("fuzz-weights.json");
    let limit = json_limit(data.len());
    if let Ok(w) = bounded("weights", data.len(), limit, || {
        EnsembleWeights::from_json_slice(data, origin)
    }) {
        let once = serde_json::to_vec(&w).expect("weights serialise");
        let again = EnsembleWeights::from_json_slice(&once, origin)
            .unwrap_or_else(|e| panic!("weights: accepted, serialised, then refused: {e}"));
        assert_eq!(again, w, "weights: read -> write -> read differs");
    }
    if let Ok(w) = bounded("trusted weights", data.len(), limit, || {
        TrustedWeights::from_json_slice(data, origin)
    }) {
        let once = serde_json::to_vec(&w).expect("trusted weights serialise");
        let again = TrustedWeights::from_json_slice(&once, origin).unwrap_or_else(|e| {
            panic!(
                "trusted weights: accepted, serialised, then refused: {e}\n{}",
                String::from_utf8_lossy(&once)
            )
        });
        let twice = serde_json::to_vec(&again).expect("serialised once already");
        assert_eq!(twice, once, "trusted weights: read -> write is not stable");
    }
}

/// 64-bit FNV-1a as hex: the content hash `model.json` keeps of
/// `model.safetensors` (bundle.rs), recomputed so the fuzzer can get past it.
fn fnv1a64_hex(bytes: &[u8]) -> String {
    format!("{:016x}", crate::input_hash(bytes))
}

/// Splits a fuzz input into the bundle's two files. Layout: one flag byte
/// (bit 0: rewrite `weights_bytes` and `weights_fnv1a64` in the JSON to match
/// the safetensors part, so mutations of the tensors are not all stopped by the
/// hash check), a little-endian u32 length of `model.json`, `model.json`, then
/// `model.safetensors` (the rest).
pub fn split_bundle(data: &[u8]) -> Option<(Vec<u8>, &[u8])> {
    let (&flag, rest) = data.split_first()?;
    let len = u32::from_le_bytes(rest.get(..4)?.try_into().ok()?) as usize;
    let rest = &rest[4..];
    let json = rest.get(..len)?;
    let tensors = &rest[len..];
    let mut json = json.to_vec();
    if flag & 1 == 1 {
        if let Ok(serde_json::Value::Object(mut m)) = serde_json::from_slice(&json) {
            m.insert("weights_bytes".into(), (tensors.len() as u64).into());
            m.insert("weights_fnv1a64".into(), fnv1a64_hex(tensors).into());
            json = serde_json::to_vec(&m).expect("a JSON object serialises");
        }
    }
    Some((json, tensors))
}

/// The inverse of [`split_bundle`] (flag 1), for the seed corpus.
pub fn join_bundle(json: &[u8], tensors: &[u8]) -> Vec<u8> {
    let mut v = vec![1u8];
    v.extend((json.len() as u32).to_le_bytes());
    v.extend(json);
    v.extend(tensors);
    v
}

/// A model bundle written from the fuzz input into a folder and loaded: no
/// panic, bounded allocation; a bundle that loads saves and loads again to the
/// same model (same fingerprint).
pub fn model_bundle(data: &[u8]) {
    let Some((json, tensors)) = split_bundle(data) else {
        return;
    };
    let dir = scratch_path("bundle");
    std::fs::create_dir_all(&dir).expect("scratch folder");
    std::fs::write(dir.join("model.json"), &json).expect("scratch model.json");
    std::fs::write(dir.join("model.safetensors"), tensors).expect("scratch model.safetensors");
    let loaded = bounded("model bundle", data.len(), json_limit(data.len()), || {
        LeapModel::load(&dir)
    });
    if let Ok(model) = loaded {
        let again_dir = scratch_path("bundle-again");
        model
            .save(&again_dir)
            .unwrap_or_else(|e| panic!("model bundle: loaded, not saveable: {e}"));
        let again = LeapModel::load(&again_dir)
            .unwrap_or_else(|e| panic!("model bundle: loaded, saved, then refused: {e}"));
        assert_eq!(
            again.fingerprint(),
            model.fingerprint(),
            "model bundle: load -> save -> load gives another model"
        );
        let _ = std::fs::remove_dir_all(&again_dir);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
