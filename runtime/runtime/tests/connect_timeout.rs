//! A consumer whose producer never appears fails with a clear, bounded error. Its own test
//! binary: it sets the process environment, which must not race with other tests.

use sm_runtime::{InputPort, Meter, Transport};

#[test]
fn open_of_missing_service_fails_after_timeout() {
    std::env::set_var("SM_CONNECT_TIMEOUT_S", "0.2");
    let prefix = format!("iox2_smct_{}_", std::process::id());
    let t = Transport::new(&prefix, "test/missing").unwrap();
    let err = InputPort::open(&t, &Meter::new(), "i", "t/missing/none").unwrap_err();
    std::env::remove_var("SM_CONNECT_TIMEOUT_S");
    assert!(
        err.to_string()
            .contains("waiting for the producer to create the service on service 't/missing/none'"),
        "{err}"
    );
    drop(t);
    let _ = sm_runtime::remove_prefix_files(&prefix);
}
