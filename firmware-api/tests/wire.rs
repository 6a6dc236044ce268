//! The serial link's wire format (`rollover_firmware_api::wire`), as properties:
//! - every message of both directions comes back bit for bit;
//! - a single flipped byte anywhere in a frame, or a dropped byte of its body, loses that
//!   frame (it is counted) and never the next one; nothing but sent frames is ever delivered;
//! - arbitrary garbage never panics the decoder, is counted byte for byte, and the frame
//!   after it decodes;
//! - the bytes of one message of every kind are pinned (a CRC of them), so that a change of
//!   the format cannot pass without a new protocol version.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use proptest::prelude::*;
use rollover_core::command::ParamError;
use rollover_core::consolidate::ConsolidationError;
use rollover_core::controller::{Chain, Request, RequestError};
use rollover_core::executor::ExecError;
use rollover_core::fisher::FisherError;
use rollover_core::trace::{Source, TraceHeader};
use rollover_firmware_api::scenario::ToyPlant;
use rollover_firmware_api::wire::{
    self, Decoder, Frame, FrameError, HelloAck, HostMessage, Learned, LinkStats, MAX_FRAME_BYTES,
    Message, Nack, RequestAck, TargetMessage, TickReply,
};
use rollover_firmware_api::{
    CommandFrame, ControllerConfig, Fault, FirmwareController, MUSCLES, Mode, SensorFrame, Status,
};

fn encoded<M: Message>(seq: u32, m: &M) -> Vec<u8> {
    let mut out = [0u8; MAX_FRAME_BYTES];
    let n = wire::encode(seq, m, &mut out).unwrap();
    out[..n].to_vec()
}

/// Every frame and error the bytes give, in order.
fn decode_all<M: Message>(d: &mut Decoder<M>, bytes: &[u8]) -> Vec<Result<Frame<M>, FrameError>> {
    bytes.iter().filter_map(|&b| d.push(b)).collect()
}

fn frames<M: Message>(out: Vec<Result<Frame<M>, FrameError>>) -> Vec<Frame<M>> {
    out.into_iter().filter_map(Result::ok).collect()
}

/// The messages as bytes, NaN payloads included (`PartialEq` on f32 is not bit equality).
fn same<M: Message>(a: &Frame<M>, seq: u32, message: &M) -> bool {
    encoded(a.seq, &a.message) == encoded(seq, message)
}

fn any_frame() -> impl Strategy<Value = SensorFrame> {
    (any::<u32>(), any::<u64>(), any::<[u32; 3]>()).prop_map(|(seq, time_us, g)| SensorFrame {
        seq,
        time_us,
        gravity_head: g.map(f32::from_bits),
    })
}

fn any_request() -> impl Strategy<Value = Request> {
    prop_oneof![
        Just(Request::Explore),
        Just(Request::Consolidate),
        Just(Request::Rest),
        proptest::collection::vec(0u8..26, 2..=9)
            .prop_map(|l| Request::Execute(Chain::new(&l).unwrap())),
    ]
}

fn any_config() -> impl Strategy<Value = ControllerConfig> {
    (any::<u64>(), any::<u64>(), 2u32..1000, 1u32..100_000).prop_map(
        |(seed, explore, frozen, ops)| ControllerConfig {
            seed,
            explore_ticks: explore,
            frozen_after_ticks: frozen,
            consolidation_ops_per_tick: ops,
            ..ControllerConfig::default()
        },
    )
}

fn any_host() -> impl Strategy<Value = HostMessage> {
    prop_oneof![
        any_config().prop_map(|config| HostMessage::Hello(TraceHeader {
            muscles: MUSCLES as u16,
            source: Source::HostSim,
            config,
        })),
        any_frame().prop_map(HostMessage::Sensor),
        any_request().prop_map(HostMessage::Request),
        Just(HostMessage::Query),
        Just(HostMessage::Bye),
    ]
}

fn any_stats() -> impl Strategy<Value = LinkStats> {
    any::<[u32; 4]>().prop_map(|[frames, bad_frames, discarded_bytes, resent]| LinkStats {
        frames,
        bad_frames,
        discarded_bytes,
        resent,
    })
}

const PARAMS: [ParamError; 5] = [
    ParamError::NonFinite,
    ParamError::IntervalNotPositive,
    ParamError::IntervalNotTickMultiple,
    ParamError::NegativeDrift,
    ParamError::SigmaNotPositive,
];

/// Every refusal the controller can give (each parameter error in each position).
fn refusals() -> Vec<RequestError> {
    let mut v = vec![
        RequestError::NotConsolidated,
        RequestError::Chain(ExecError::ChainLength),
        RequestError::Chain(ExecError::MissingPrimitive { from: 2, to: 1 }),
        RequestError::Consolidation(ConsolidationError::Config),
        RequestError::Consolidation(ConsolidationError::Relabelled),
    ];
    for p in PARAMS {
        v.push(RequestError::Chain(ExecError::Params(p)));
        v.push(RequestError::Consolidation(ConsolidationError::Fisher(FisherError::Params(p))));
    }
    for f in [
        FisherError::BadConfig,
        FisherError::TooFewTrials,
        FisherError::TooManyTrials,
        FisherError::InputsChanged,
        FisherError::NoActiveMuscles,
        FisherError::NotPositiveDefinite,
        FisherError::NoSeparation,
        FisherError::NoConvergence,
        FisherError::NonFinite,
    ] {
        v.push(RequestError::Consolidation(ConsolidationError::Fisher(f)));
    }
    v
}

fn any_mode() -> impl Strategy<Value = Mode> {
    (0u8..4).prop_map(|c| Mode::from_code(c).unwrap())
}

fn any_tick() -> impl Strategy<Value = TickReply> {
    (
        any::<u32>(),
        proptest::option::of(0usize..Fault::COUNT),
        proptest::collection::vec(any::<u32>(), MUSCLES),
        any::<u32>(),
        any_mode(),
        any::<bool>(),
        any_stats(),
    )
        .prop_map(|(seq, fault, bits, theta, mode, consolidated, link)| {
            let fault = fault.map(|i| Fault::ALL[i]);
            let mut activation = [0.0f32; MUSCLES];
            activation.iter_mut().zip(&bits).for_each(|(a, b)| *a = f32::from_bits(*b));
            TickReply {
                status: Status::from_fault(fault),
                output: CommandFrame { seq, activation, fault },
                // A rejected frame has no theta; u32::MAX is the wire's "none".
                theta: (fault.is_none() && theta != u32::MAX).then_some(f32::from_bits(theta)),
                mode,
                consolidated,
                link,
            }
        })
}

fn any_target() -> impl Strategy<Value = TargetMessage> {
    let refusal = proptest::option::of(proptest::sample::select(refusals()));
    prop_oneof![
        (prop_oneof![Just(Status::Ok), Just(Status::ErrConfig)], any::<u16>(), any_stats())
            .prop_map(|(status, muscles, link)| TargetMessage::HelloAck(HelloAck {
                status,
                muscles,
                link
            })),
        any_tick().prop_map(TargetMessage::Commands),
        (refusal, any_mode(), any_stats()).prop_map(|(refused, mode, link)| {
            let status = if refused.is_some() { Status::ErrRequest } else { Status::Ok };
            TargetMessage::RequestAck(RequestAck { status, refused, mode, link })
        }),
        (any::<u64>(), any::<[u32; Fault::COUNT]>(), any_stats()).prop_map(
            |(ticks, faults, link)| {
                let mut l = *learned();
                l.ticks = ticks;
                l.faults = faults;
                l.link = link;
                TargetMessage::Learned(l)
            }
        ),
        any_stats().prop_map(TargetMessage::ByeAck),
        (0u8..8, any_stats()).prop_map(|(error, link)| TargetMessage::Nack(Nack { error, link })),
    ]
}

/// What a controller learned on the toy plant (stable states, and an execute refusal's
/// executor state), once for all cases.
fn learned() -> &'static Learned {
    static L: std::sync::OnceLock<Learned> = std::sync::OnceLock::new();
    L.get_or_init(|| {
        let mut c = Box::new(FirmwareController::new(ControllerConfig::default()).unwrap());
        let mut plant = ToyPlant::new();
        let mut frame = plant.frame();
        for _ in 0..20_000 {
            let s = SensorFrame {
                seq: frame.seq,
                time_us: frame.time_us,
                gravity_head: frame.gravity_head,
            };
            let out = c.tick(&s);
            frame = plant.tick(&out.activation);
        }
        Learned::of(&c, LinkStats::default())
    })
}

#[test]
fn the_learned_message_carries_states() {
    let l = learned();
    assert!(!l.states().is_empty(), "the toy plant gave no stable states");
    let f = Frame { seq: 9, message: TargetMessage::Learned(*l) };
    let mut d = Decoder::<TargetMessage>::new();
    let got = frames(decode_all(&mut d, &encoded(f.seq, &f.message)));
    assert_eq!(got, vec![f]);
    let TargetMessage::Learned(back) = got[0].message else { panic!() };
    assert_eq!(back.states(), l.states());
    assert_eq!(back.digest, l.digest);
}

#[test]
fn every_kind_fits_the_largest_frame_and_has_no_zero_inside() {
    let tick = TickReply {
        status: Status::Ok,
        output: CommandFrame { seq: 0, activation: [f32::from_bits(0); MUSCLES], fault: None },
        theta: Some(0.0),
        mode: Mode::Explore,
        consolidated: false,
        link: LinkStats::default(),
    };
    let bytes = encoded(u32::MAX, &TargetMessage::Commands(tick));
    assert!(bytes.len() <= MAX_FRAME_BYTES);
    assert_eq!(bytes[0], 0);
    assert_eq!(*bytes.last().unwrap(), 0);
    assert!(bytes[1..bytes.len() - 1].iter().all(|&b| b != 0));
    // Too small a buffer is an error, not a panic or a cut frame.
    let mut small = [0u8; 100];
    assert!(wire::encode(1, &TargetMessage::Commands(tick), &mut small).is_err());
}

/// The module docs' table of payload lengths.
#[test]
fn payload_lengths_are_the_documented_ones() {
    use wire::Kind::*;
    let documented = [
        (Hello, 132),
        (Sensor, 24),
        (Request, 11),
        (Query, 0),
        (Bye, 0),
        (HelloAck, 19),
        (Commands, 611),
        (RequestAck, 22),
        (Learned, 339),
        (ByeAck, 16),
        (Nack, 17),
    ];
    for (kind, bytes) in documented {
        assert_eq!(kind.payload_bytes(), bytes, "{kind:?}");
        assert_eq!(wire::Kind::from_code(kind as u8), Some(kind));
    }
}

#[test]
fn a_frame_of_the_other_direction_is_refused() {
    let bytes = encoded(3, &HostMessage::Query);
    let mut d = Decoder::<TargetMessage>::new();
    assert_eq!(decode_all(&mut d, &bytes), vec![Err(FrameError::Kind(b'Q'))]);
    assert_eq!(d.counters().errors[FrameError::Kind(0).code() as usize], 1);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn host_messages_round_trip(seq in any::<u32>(), m in any_host()) {
        let mut d = Decoder::<HostMessage>::new();
        let got = frames(decode_all(&mut d, &encoded(seq, &m)));
        prop_assert_eq!(got.len(), 1);
        prop_assert!(same(&got[0], seq, &m));
        prop_assert_eq!(d.counters().frames, 1);
        prop_assert_eq!(d.counters().discarded_bytes, 0);
    }

    #[test]
    fn target_messages_round_trip(seq in any::<u32>(), m in any_target()) {
        let mut d = Decoder::<TargetMessage>::new();
        let got = frames(decode_all(&mut d, &encoded(seq, &m)));
        prop_assert_eq!(got.len(), 1);
        prop_assert!(same(&got[0], seq, &m));
    }

    /// One byte of the first of three frames changed (to any other value, 0 included): the
    /// first is lost and counted, the other two arrive.
    #[test]
    fn a_flipped_byte_loses_one_frame(
        m in proptest::collection::vec(any_target(), 3),
        at in any::<proptest::sample::Index>(),
        xor in 1u8..=255,
    ) {
        let parts: Vec<Vec<u8>> = m.iter().enumerate().map(|(i, m)| encoded(i as u32, m)).collect();
        let mut first = parts[0].clone();
        let i = at.index(first.len());
        first[i] ^= xor;
        let stream = [first, parts[1].clone(), parts[2].clone()].concat();
        let mut d = Decoder::<TargetMessage>::new();
        let got = frames(decode_all(&mut d, &stream));
        prop_assert_eq!(got.len(), 2, "flip at {} of {}", i, parts[0].len());
        prop_assert!(same(&got[0], 1, &m[1]));
        prop_assert!(same(&got[1], 2, &m[2]));
        prop_assert!(d.counters().bad_frames() >= 1);
    }

    /// One byte of the first of three frames lost: a body byte loses that frame (counted), a
    /// delimiter costs nothing (each frame has two); the other two always arrive.
    #[test]
    fn a_dropped_byte_loses_at_most_one_frame(
        m in proptest::collection::vec(any_host(), 3),
        at in any::<proptest::sample::Index>(),
    ) {
        let parts: Vec<Vec<u8>> = m.iter().enumerate().map(|(i, m)| encoded(i as u32, m)).collect();
        let mut first = parts[0].clone();
        let i = at.index(first.len());
        let delimiter = first.remove(i) == wire::DELIMITER;
        let stream = [first, parts[1].clone(), parts[2].clone()].concat();
        let mut d = Decoder::<HostMessage>::new();
        let got = frames(decode_all(&mut d, &stream));
        let lost = if delimiter { 0 } else { 1 };
        prop_assert_eq!(got.len(), 3 - lost);
        if delimiter {
            prop_assert!(same(&got[0], 0, &m[0]));
        } else {
            prop_assert_eq!(d.counters().bad_frames(), 1);
        }
        prop_assert!(same(&got[got.len() - 2], 1, &m[1]));
        prop_assert!(same(&got[got.len() - 1], 2, &m[2]));
    }

    /// Garbage of any length and content: no panic, every non-delimiter byte of it counted as
    /// discarded, and the frame after it decodes.
    #[test]
    fn garbage_is_counted_and_the_next_frame_decodes(
        garbage in prop_oneof![
            proptest::collection::vec(any::<u8>(), 0..3000),
            // No delimiter at all: the decoder must give up on the chunk (overlong).
            proptest::collection::vec(1u8..=255, 0..3000),
        ],
        m in any_host(),
    ) {
        let mut d = Decoder::<HostMessage>::new();
        let out = decode_all(&mut d, &garbage);
        let delivered = out.iter().filter(|r| r.is_ok()).count();
        prop_assert_eq!(delivered, 0, "garbage decoded as a frame");
        let nonzero = garbage.iter().filter(|&&b| b != 0).count() as u32;
        let got = frames(decode_all(&mut d, &encoded(7, &m)));
        prop_assert_eq!(d.counters().discarded_bytes, nonzero);
        prop_assert_eq!(got.len(), 1);
        prop_assert!(same(&got[0], 7, &m));
    }

    /// A long stream hit by drops, flips and inserted bytes at random: only frames that were
    /// sent come out, in order, and the undamaged ones all do.
    #[test]
    fn a_noisy_line_delivers_only_sent_frames_in_order(
        m in proptest::collection::vec(any_host(), 1..40),
        hits in proptest::collection::vec((any::<proptest::sample::Index>(), 0u8..3, any::<u8>()), 0..8),
    ) {
        let parts: Vec<Vec<u8>> = m.iter().enumerate().map(|(i, m)| encoded(i as u32, m)).collect();
        let mut damaged = vec![false; parts.len()];
        let mut stream: Vec<(usize, u8)> = parts
            .iter()
            .enumerate()
            .flat_map(|(i, p)| p.iter().map(move |&b| (i, b)))
            .collect();
        for (at, what, byte) in hits {
            if stream.is_empty() { break; }
            let i = at.index(stream.len());
            let owner = stream[i].0;
            match what {
                0 => { stream.remove(i); }
                1 => stream[i].1 ^= byte.max(1),
                _ => stream.insert(i, (owner, byte)),
            }
            damaged[owner] = true;
        }
        let bytes: Vec<u8> = stream.iter().map(|&(_, b)| b).collect();
        let mut d = Decoder::<HostMessage>::new();
        let got = frames(decode_all(&mut d, &bytes));
        let mut next = 0;
        for f in &got {
            let i = f.seq as usize;
            prop_assert!(i >= next && i < m.len(), "frame {} out of order", i);
            prop_assert!(same(f, f.seq, &m[i]));
            next = i + 1;
        }
        let intact = damaged.iter().filter(|d| !**d).count();
        prop_assert!(got.len() >= intact, "{} of {} intact frames", got.len(), intact);
    }
}

/// One message of every kind with fixed contents, encoded back to back: the bytes a board
/// built from an earlier commit of this protocol version must still understand. Changing them
/// is changing the protocol, which needs a new [`wire::VERSION`].
fn one_of_every_kind() -> Vec<u8> {
    let link = LinkStats { frames: 1, bad_frames: 2, discarded_bytes: 3, resent: 4 };
    let mut activation = [0.0f32; MUSCLES];
    activation.iter_mut().enumerate().for_each(|(i, a)| *a = i as f32 / 146.0);
    let host = [
        HostMessage::Hello(TraceHeader {
            muscles: MUSCLES as u16,
            source: Source::HostSim,
            config: ControllerConfig::default(),
        }),
        HostMessage::Sensor(SensorFrame {
            seq: 5,
            time_us: 100_000,
            gravity_head: [0.25, -9.81, 0.5],
        }),
        HostMessage::Request(Request::Execute(Chain::new(&[0, 1, 0]).unwrap())),
        HostMessage::Query,
        HostMessage::Bye,
    ];
    let target = [
        TargetMessage::HelloAck(HelloAck { status: Status::Ok, muscles: MUSCLES as u16, link }),
        TargetMessage::Commands(TickReply {
            status: Status::Ok,
            output: CommandFrame { seq: 5, activation, fault: None },
            theta: Some(1.5),
            mode: Mode::Explore,
            consolidated: false,
            link,
        }),
        TargetMessage::RequestAck(RequestAck {
            status: Status::ErrRequest,
            refused: Some(RequestError::Chain(ExecError::MissingPrimitive { from: 2, to: 1 })),
            mode: Mode::Rest,
            link,
        }),
        TargetMessage::Learned(*learned()),
        TargetMessage::ByeAck(link),
        TargetMessage::Nack(Nack { error: 3, link }),
    ];
    let mut bytes = Vec::new();
    for (seq, m) in host.iter().enumerate() {
        bytes.extend(encoded(seq as u32 + 1, m));
    }
    for (seq, m) in target.iter().enumerate() {
        bytes.extend(encoded(seq as u32 + 1, m));
    }
    bytes
}

#[test]
fn the_bytes_on_the_line_are_pinned() {
    let bytes = one_of_every_kind();
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC).checksum(&bytes);
    assert_eq!((bytes.len(), crc), (1336, 0xc14d_8412), "crc32 {crc:08x}");
}
