//! `macrpo recover`: an MCAP recording cut short (a kill, a full disk) made readable again.
//!
//! A recording's summary and index are written when it finishes, so a cut file has none, and
//! indexed readers (Foxglove, `mcap info`, the `mcap` Python package's `iter_messages`) see no
//! message in it. Every chunk closed before the cut is intact ([`crate::record`] closes one
//! after each episode): a streaming read gets them, and they are written again, with the same
//! schema and channel ids, into a new file that has a summary and an index.

use anyhow::{Context, Result, bail};
use std::collections::BTreeSet;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// What a recovery found and wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recovered {
    /// Messages written to the new file.
    pub messages: u64,
    /// Channels they are on.
    pub channels: usize,
    /// Log time of the last message, ns.
    pub last_log_time: u64,
    /// Why the streaming read stopped where it did (the cut).
    pub stopped_by: String,
}

/// The default name of `input`'s recovered copy: `cut.mcap` -> `cut.recovered.mcap`.
pub fn default_output(input: &Path) -> PathBuf {
    let stem = input.file_stem().map_or_else(|| "recording".into(), |s| s.to_string_lossy().into_owned());
    input.with_file_name(format!("{stem}.recovered.mcap"))
}

/// Reads every message of `input` up to its cut and writes them into `output` (through a
/// temporary file, renamed once complete). A file that is complete already (it has a summary)
/// is an error that says so, as is one with no readable message.
pub fn recover(input: &Path, output: &Path) -> Result<Recovered> {
    let bytes = std::fs::read(input).with_context(|| format!("reading {}", input.display()))?;
    if matches!(mcap::Summary::read(&bytes), Ok(Some(_))) {
        bail!("{} is complete (it has its summary and index): nothing to recover", input.display());
    }
    let stream = mcap::MessageStream::new(&bytes)
        .with_context(|| format!("{} does not start as an MCAP file", input.display()))?;
    let tmp = output.with_extension("mcap.tmp");
    let file = std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let options = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(512 * 1024))
        .library(format!("macrpo {} (recovered)", env!("CARGO_PKG_VERSION")));
    let mut writer = options.create(BufWriter::new(file)).context("starting the recovered MCAP file")?;
    let (mut schemas, mut channels) = (BTreeSet::new(), BTreeSet::new());
    let mut found = Recovered { messages: 0, channels: 0, last_log_time: 0, stopped_by: "its end".into() };
    for m in stream {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                found.stopped_by = e.to_string();
                break;
            }
        };
        let ch = &m.channel;
        let schema_id = match &ch.schema {
            Some(s) => {
                if schemas.insert(s.id) {
                    writer.add_schema_with_id(s.id, &s.name, &s.encoding, &s.data)?;
                }
                s.id
            }
            None => 0,
        };
        if channels.insert(ch.id) {
            writer.add_channel_with_id(ch.id, schema_id, &ch.topic, &ch.message_encoding, &ch.metadata)?;
        }
        let header = mcap::records::MessageHeader {
            channel_id: ch.id,
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        writer.write_to_known_channel(&header, &m.data)?;
        found.messages += 1;
        found.last_log_time = found.last_log_time.max(m.log_time);
    }
    if found.messages == 0 {
        drop(writer);
        let _ = std::fs::remove_file(&tmp);
        bail!(
            "{} holds no complete chunk of messages (the recording was cut before its first episode ended; \
             the streaming read stopped at {}): nothing to recover",
            input.display(),
            found.stopped_by
        );
    }
    writer.finish().context("writing the recovered file's summary")?;
    drop(writer);
    std::fs::rename(&tmp, output).with_context(|| format!("renaming {} to {}", tmp.display(), output.display()))?;
    found.channels = channels.len();
    Ok(found)
}
