//! An MCAP channel of JSON messages with a JSON schema, as Foxglove reads them: the record's
//! viewing channels and the simulator's recordings are written alike.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use serde_json::Value;

/// Adds the channel `topic` with the schema `schema_name` (`schema`) to `writer`; returns its id.
pub fn add<W: Write + Seek>(
    writer: &mut mcap::Writer<W>,
    topic: &str,
    schema_name: &str,
    schema: &Value,
) -> mcap::McapResult<u16> {
    let schema_id =
        writer.add_schema(schema_name, detour_viz::SCHEMA_ENCODING, schema.to_string().as_bytes())?;
    writer.add_channel(schema_id, topic, detour_viz::MESSAGE_ENCODING, &BTreeMap::new())
}

/// Writes `data` on `channel_id`, logged and published at `t_ns`, as message `sequence`.
pub fn write<W: Write + Seek>(
    writer: &mut mcap::Writer<W>,
    channel_id: u16,
    sequence: u32,
    t_ns: u64,
    data: &[u8],
) -> mcap::McapResult<()> {
    let header = mcap::records::MessageHeader { channel_id, sequence, log_time: t_ns, publish_time: t_ns };
    writer.write_to_known_channel(&header, data)
}
