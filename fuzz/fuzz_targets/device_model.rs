//! Feeds arbitrary bytes to both device models under settings chosen by the first byte.
//! Checks that nothing panics and that the models' invariants hold.
#![no_main]

use libfuzzer_sys::fuzz_target;
use protocol_pololu::device::maestro::{
    MaestroEvent, MaestroModel, MaestroModelKind, MaestroSettings,
};
use protocol_pololu::device::ssc::{SscBoard, SscMode, SscModel, SscSettings};

fuzz_target!(|data: &[u8]| {
    let Some((&config, bytes)) = data.split_first() else {
        return;
    };
    let kind = match config & 3 {
        0 => MaestroModelKind::Micro6,
        1 => MaestroModelKind::Mini12,
        2 => MaestroModelKind::Mini18,
        _ => MaestroModelKind::Mini24,
    };
    let mut settings = MaestroSettings::factory(kind);
    settings.crc = config & 4 != 0;
    settings.device_number = if config & 8 != 0 { 1 } else { 12 };
    settings.mini_ssc_offset = if config & 16 != 0 { 12 } else { 0 };
    let mut maestro = MaestroModel::new(settings);
    let mut events = 0usize;
    maestro.push_slice(bytes, &mut |e| {
        events += 1;
        if let MaestroEvent::Executed {
            command,
            reply: Some(reply),
            ..
        } = e
        {
            // A reply is exactly what its query promises, and parses back to itself.
            assert_eq!(command.reply_kind(), Some(reply.kind()));
            let mut buf = [0u8; 2];
            let n = reply.encode(&mut buf).expect("2 bytes suffice");
            assert_eq!(
                reply.kind().decode(&buf[..n]).expect("own reply"),
                (reply, &[][..])
            );
        }
    });
    assert!(events <= 2 * bytes.len());
    assert_eq!(maestro.targets().len(), kind.channels());
    for (ch, &t) in maestro.targets().iter().enumerate() {
        let s = &maestro.settings().channels[ch];
        assert!(
            t == 0 || (s.min..=s.max).contains(&t),
            "target {t} outside Min/Max"
        );
    }

    let board = if config & 32 != 0 {
        SscBoard::Servo8
    } else {
        SscBoard::Servo16
    };
    let mode = if config & 64 != 0 {
        SscMode::MiniSsc
    } else {
        SscMode::Pololu
    };
    let mut ssc = SscModel::new(SscSettings::new(board, mode));
    ssc.push_slice(bytes, &mut |_| {});
    for i in 0..board.servos() {
        let q = ssc.servo(i).expect("servo exists").position_qus;
        assert!((1000..=11000).contains(&q), "pulse {q} outside 250-2750 us");
    }
});
