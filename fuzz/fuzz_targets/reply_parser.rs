//! Parses arbitrary bytes as every reply kind and as packets of every protocol. Checks that
//! nothing panics and that whatever parses re-encodes to exactly the bytes it consumed.
#![no_main]

use libfuzzer_sys::fuzz_target;
use protocol_pololu::maestro::{Framing, MaestroCommand};
use protocol_pololu::mini_ssc::MiniSscCommand;
use protocol_pololu::reply::ReplyKind;
use protocol_pololu::ssc::SscCommand;

fuzz_target!(|data: &[u8]| {
    for kind in [
        ReplyKind::Position,
        ReplyKind::MovingState,
        ReplyKind::Errors,
        ReplyKind::ScriptStatus,
    ] {
        if let Ok((reply, rest)) = kind.decode(data) {
            let used = data.len() - rest.len();
            assert_eq!(used, kind.len());
            let mut buf = [0u8; 2];
            let n = reply.encode(&mut buf).expect("2 bytes suffice");
            assert_eq!(&buf[..n], &data[..used]);
        }
    }
    for crc in [false, true] {
        if let Ok((packet, rest)) = MaestroCommand::decode(data, crc) {
            let used = data.len() - rest.len();
            let framing = Framing {
                addressing: packet.addressing,
                crc,
            };
            let bytes = packet
                .command
                .to_vec(framing)
                .expect("decoded commands are valid");
            assert_eq!(&bytes[..], &data[..used]);
        }
    }
    if let Ok((cmd, rest)) = SscCommand::decode(data) {
        let used = data.len() - rest.len();
        assert_eq!(
            &cmd.to_vec().expect("decoded commands are valid")[..],
            &data[..used]
        );
    }
    if let Ok((cmd, rest)) = MiniSscCommand::decode(data) {
        let used = data.len() - rest.len();
        assert_eq!(
            &cmd.to_vec().expect("decoded commands are valid")[..],
            &data[..used]
        );
    }
});
