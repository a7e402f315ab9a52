//! The policy server answers what local inference answers, and names what it refuses.

use laei_policy::Policy;
use laei_policy::serve::{Answer, Request, Response, Server};
use std::path::Path;

fn policy() -> Policy {
    Policy::load_dir(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/laei")).expect("policy")
}

#[test]
fn answers_equal_local_inference_and_bad_requests_are_refused() {
    let mut local = policy();
    let mut server = Server::new(policy());
    let dim = local.metadata().obs_dim;
    for k in 0..20u32 {
        let obs: Vec<f64> = (0..dim)
            .map(|i| ((i as f64 + 1.0) * (k as f64 + 0.5)).sin() * 0.7)
            .collect();
        let want = local.act(&obs).expect("act");
        let out = server
            .handle(&Request { seq: k, obs }.encode())
            .expect("answer");
        let r = Response::decode(&out).expect("response");
        assert_eq!(r.seq, k);
        match r.answer {
            Answer::Action { raw, force, .. } => {
                assert_eq!(raw, want.raw);
                assert_eq!(force, want.force);
            }
            other => panic!("{other:?}"),
        }
    }
    // Wrong length: malformed, with the reason.
    let short = Request {
        seq: 99,
        obs: vec![0.0; 3],
    }
    .encode();
    let r = Response::decode(&server.handle(&short).expect("answer")).expect("response");
    assert_eq!(r.seq, 99);
    assert!(
        matches!(&r.answer, Answer::Malformed(m) if m.contains("50")),
        "{:?}",
        r.answer
    );
    // A NaN never reaches the network.
    let mut obs = vec![0.0; dim];
    obs[4] = f64::NAN;
    let r = Response::decode(
        &server
            .handle(&Request { seq: 5, obs }.encode())
            .expect("answer"),
    )
    .expect("response");
    assert!(
        matches!(&r.answer, Answer::Refused(m) if m.contains("observation[4]")),
        "{:?}",
        r.answer
    );
    // A truncated request still names its sequence number; garbage gets no answer.
    let mut cut = Request {
        seq: 6,
        obs: vec![0.0; dim],
    }
    .encode();
    cut.truncate(40);
    let r = Response::decode(&server.handle(&cut).expect("answer")).expect("response");
    assert!(matches!(r.answer, Answer::Malformed(_)));
    assert_eq!(server.handle(b"hello"), None);
    let s = server.stats();
    assert_eq!(
        (s.requests, s.answered, s.malformed, s.refused),
        (24, 20, 3, 1)
    );
}
