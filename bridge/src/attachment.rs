//! The sample attachment: the source message's header, so that a remote
//! side can measure the hop latency and spot lost or reordered messages.
//! Layout, little-endian: sequence u64, CLOCK_MONOTONIC stamp ns u64,
//! publisher id u32, wire version u16 (22 bytes).

use cis_core::wire::Header;

pub const LEN: usize = 22;

pub fn encode(header: &Header) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(LEN);
    bytes.extend_from_slice(&header.sequence.to_le_bytes());
    bytes.extend_from_slice(&header.stamp_ns.to_le_bytes());
    bytes.extend_from_slice(&header.publisher_id.to_le_bytes());
    bytes.extend_from_slice(&header.version.to_le_bytes());
    bytes
}

pub fn decode(bytes: &[u8]) -> Option<Header> {
    if bytes.len() != LEN {
        return None;
    }
    Some(Header {
        sequence: u64::from_le_bytes(bytes[0..8].try_into().ok()?),
        stamp_ns: u64::from_le_bytes(bytes[8..16].try_into().ok()?),
        publisher_id: u32::from_le_bytes(bytes[16..20].try_into().ok()?),
        version: u16::from_le_bytes(bytes[20..22].try_into().ok()?),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let header = Header {
            version: 1,
            sequence: 42,
            publisher_id: 7,
            stamp_ns: 123_456_789,
        };
        assert_eq!(decode(&encode(&header)), Some(header));
        assert_eq!(decode(&[0; 5]), None);
    }
}
