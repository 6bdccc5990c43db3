mod common;
use common::*;
use sinscal_pipeline::transport::ipc::IpcContext;
use sinscal_pipeline::transport::{Receiver, ReceiverOptions, Sender, SenderOptions};
use sinscal_pipeline::wire::RawImuMsg;
use sinscal_pipeline::stamps::Stamps;
use std::time::Duration;

#[test]
fn one_pipeline_threads() {
    let pipeline = test_pipeline("dbg");
    let env = parent_env(&pipeline);
    let ctx = IpcContext::new(&env, "receiver").unwrap();
    let mut rx = ctx.receiver::<RawImuMsg>("raw", ReceiverOptions::new()).unwrap();
    let e2 = env.clone();
    let h = std::thread::spawn(move || {
        let ctx = IpcContext::new(&e2, "sender").unwrap();
        let mut tx = ctx.sender::<RawImuMsg>("raw", SenderOptions::new()).unwrap();
        for i in 0..10 {
            let r = tx.send(&RawImuMsg::sample(Stamps::new(i, 0), Default::default()));
            eprintln!("send {i}: {r:?}");
        }
    });
    h.join().unwrap();
    for _ in 0..11 {
        eprintln!("recv: {:?}", rx.recv(Duration::from_millis(200)).map(|m| m.map(|m| m.link_seq)));
    }
}
