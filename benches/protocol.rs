//! Criterion benchmarks of `nereis::pololu`: encoding one frame of 10 channels (target:
//! under 100 ns), and the device model decoding it.
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nereis::pololu::calibration::{Calibration, ChannelCalibration, LimitPolicy};
use nereis::pololu::device::maestro::{MaestroModel, MaestroModelKind, MaestroSettings};
use nereis::pololu::frame::{FrameEncoder, FrameProtocol};
use nereis::pololu::maestro::{Framing, MaestroCommand, encode_multiple_targets};
use nereis::pololu::wire::crc7;

/// One frame of the 11-link robot's forward gait (10 joints, radians).
const ANGLES: [f64; 10] = [
    0.31, 0.45, 0.52, 0.49, 0.35, 0.14, -0.09, -0.30, -0.45, -0.52,
];

fn encoder(protocol: FrameProtocol) -> FrameEncoder {
    let cal = Calibration::uniform(10, 0, ChannelCalibration::hobby_servo()).unwrap();
    FrameEncoder::new(cal, protocol, LimitPolicy::Reject).unwrap()
}

fn frames(c: &mut Criterion) {
    let mut buf = [0u8; 128];
    for (name, protocol) in [
        (
            "frame10/maestro_multi_target_compact",
            FrameProtocol::MaestroMultipleTargets(Framing::COMPACT),
        ),
        (
            "frame10/maestro_multi_target_pololu_crc",
            FrameProtocol::MaestroMultipleTargets(Framing::pololu(12).with_crc(true)),
        ),
        (
            "frame10/maestro_set_target_compact",
            FrameProtocol::MaestroSetTarget(Framing::COMPACT),
        ),
        ("frame10/ssc_absolute", FrameProtocol::SscAbsolute),
    ] {
        let enc = encoder(protocol);
        c.bench_function(name, |b| {
            b.iter(|| {
                enc.encode_frame(black_box(&ANGLES), black_box(&mut buf))
                    .unwrap()
                    .len
            })
        });
    }
    let targets = [
        6000u16, 6100, 6200, 6300, 6400, 5600, 5700, 5800, 5900, 6000,
    ];
    c.bench_function("frame10/targets_only_multi_target", |b| {
        b.iter(|| {
            encode_multiple_targets(Framing::COMPACT, 0, black_box(&targets), &mut buf).unwrap()
        })
    });
    let cmd = MaestroCommand::SetTarget {
        channel: 3,
        target: 6000,
    };
    c.bench_function("command/set_target_compact", |b| {
        b.iter(|| black_box(cmd).encode(Framing::COMPACT, &mut buf).unwrap())
    });
    let packet = encoder(FrameProtocol::MaestroMultipleTargets(Framing::COMPACT));
    let mut bytes = [0u8; 23];
    packet.encode_frame(&ANGLES, &mut bytes).unwrap();
    c.bench_function("crc7/23_bytes", |b| b.iter(|| crc7(black_box(&bytes))));
    let mut model = MaestroModel::new(MaestroSettings::factory(MaestroModelKind::Mini24));
    c.bench_function("device_model/decode_frame10", |b| {
        b.iter(|| {
            let mut n = 0u32;
            model.push_slice(black_box(&bytes), &mut |_| n += 1);
            n
        })
    });
}

criterion_group!(benches, frames);
criterion_main!(benches);
