//! The key file: a world- or group-readable key is refused, a private one loads.

#[cfg(unix)]
#[test]
fn a_key_file_others_can_read_is_refused_and_a_private_one_loads() {
    use laei_proto::{ProtoError, SigningKey};
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("swarm.key");
    let hex = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff";
    std::fs::write(&path, hex).expect("write");
    for mode in [0o644, 0o640, 0o604] {
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode)).expect("chmod");
        let err = SigningKey::load(&path).expect_err("refused");
        assert!(
            matches!(err, ProtoError::KeyPermissions { mode: m, .. } if m == mode),
            "{err}"
        );
        let text = err.to_string();
        assert!(text.contains("chmod 600") && !text.contains(hex), "{text}");
    }
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).expect("chmod");
    let key = SigningKey::load(&path).expect("a private key loads");
    assert_eq!(key.to_hex(), hex);
}
