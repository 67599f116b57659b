//! The header + payload container.

use asfm_types::{Artifact, ArtifactKind, ValidationError};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The four bytes every artifact file starts with.
pub const MAGIC: [u8; 4] = *b"ASFM";
/// The container format this build writes and reads.
pub const FORMAT_VERSION: u16 = 6;

/// A blake3 digest.
pub type Digest = [u8; 32];

/// Lowercase hex of a digest (for manifests and messages).
pub fn digest_hex(d: &Digest) -> String {
    d.iter().map(|b| format!("{b:02x}")).collect()
}

/// Where an artifact came from: recorded in its header.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Provenance {
    /// Producing stage name (`sim`, `rayspace`, ...).
    pub stage: String,
    /// Producing stage version.
    pub stage_version: u32,
    /// blake3 of the stage's canonical params.
    pub params_digest: Digest,
    /// The artifacts it read: (name, payload digest), in a fixed order.
    pub inputs: Vec<(String, Digest)>,
}

impl Provenance {
    /// A provenance with no params digest and no inputs (tests, imports).
    pub fn new(stage: &str, stage_version: u32) -> Self {
        Self {
            stage: stage.to_string(),
            stage_version,
            params_digest: [0; 32],
            inputs: vec![],
        }
    }
}

/// The decoded header of an artifact file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    /// Container format version.
    pub format_version: u16,
    /// Artifact kind.
    pub kind: ArtifactKind,
    /// Where it came from.
    pub provenance: Provenance,
    /// Payload length in bytes.
    pub payload_len: u64,
    /// blake3 of the payload: the artifact's identity for cache keys.
    pub payload_digest: Digest,
    /// Header length in bytes.
    pub header_len: u32,
}

/// Everything that can go wrong reading or writing an artifact. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The operating system refused.
    #[error("{path}: {action}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done (`reading`, `writing`, `renaming into place`).
        action: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file does not start with `ASFM`.
    #[error("{path}: not an asfm artifact file (it does not start with the magic bytes `ASFM`)")]
    NotAsfm {
        /// The file.
        path: PathBuf,
    },
    /// The file ends before the header or payload does.
    #[error(
        "{path}: truncated: {what} needs {expected} bytes but the file has {actual}; rerun the stage that made it"
    )]
    Truncated {
        /// The file.
        path: PathBuf,
        /// `header` or `payload`.
        what: &'static str,
        /// Bytes needed.
        expected: u64,
        /// Bytes present.
        actual: u64,
    },
    /// Made by a newer asfm.
    #[error(
        "{path}: made by a newer asfm (format version {found}; this build reads version {supported}); upgrade asfm"
    )]
    NewerFormat {
        /// The file.
        path: PathBuf,
        /// The file's version.
        found: u16,
        /// This build's version.
        supported: u16,
    },
    /// Made by an older asfm with no migration.
    #[error(
        "{path}: made by an older asfm (format version {found}; this build reads version {supported}); rerun the stage that made it"
    )]
    OlderFormat {
        /// The file.
        path: PathBuf,
        /// The file's version.
        found: u16,
        /// This build's version.
        supported: u16,
    },
    /// The header is damaged.
    #[error("{path}: the header is corrupt ({reason}); rerun the stage that made it")]
    CorruptHeader {
        /// The file.
        path: PathBuf,
        /// What did not check out.
        reason: String,
    },
    /// Another kind than expected.
    #[error("{path}: holds a `{found}` artifact where a `{expected}` artifact was expected")]
    WrongKind {
        /// The file.
        path: PathBuf,
        /// What the caller wanted.
        expected: ArtifactKind,
        /// What the file holds.
        found: ArtifactKind,
    },
    /// The payload's blake3 does not match the header.
    #[error(
        "{path}: payload checksum mismatch (the file was modified or damaged after it was written); rerun the stage that made it"
    )]
    ChecksumMismatch {
        /// The file.
        path: PathBuf,
    },
    /// The payload could not be decoded.
    #[error("{path}: the payload does not decode as `{kind}`: {reason}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// The kind expected.
        kind: ArtifactKind,
        /// The decoder's message.
        reason: String,
    },
    /// The payload could not be encoded.
    #[error("encoding `{kind}`: {reason}")]
    Encode {
        /// The kind.
        kind: ArtifactKind,
        /// The encoder's message.
        reason: String,
    },
    /// The decoded value is inconsistent.
    #[error("{path}: {source}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What `validate()` found.
        source: ValidationError,
    },
}

fn bincode_config() -> impl bincode::config::Config {
    bincode::config::standard()
}

/// Encodes an artifact as header + payload bytes.
pub fn encode<A: Artifact>(value: &A, provenance: &Provenance) -> Result<Vec<u8>, Error> {
    let (mut header, payload) = encode_parts(value, provenance)?;
    header.reserve_exact(payload.len());
    header.extend_from_slice(&payload);
    Ok(header)
}

/// The header bytes and the payload bytes of an artifact, apart (so a large payload is never
/// copied). The payload's size is counted first so it is allocated once: an imported
/// 20 000 × 500 trajectory matrix is 170 MB.
fn encode_parts<A: Artifact>(
    value: &A,
    provenance: &Provenance,
) -> Result<(Vec<u8>, Vec<u8>), Error> {
    let encode_error = |e: bincode::error::EncodeError| Error::Encode {
        kind: A::KIND,
        reason: e.to_string(),
    };
    let mut size = bincode::enc::write::SizeWriter::default();
    bincode::serde::encode_into_writer(value, &mut size, bincode_config()).map_err(encode_error)?;
    let mut payload = Vec::with_capacity(size.bytes_written);
    bincode::serde::encode_into_std_write(value, &mut payload, bincode_config())
        .map_err(encode_error)?;
    let payload_digest: Digest = *blake3::hash(&payload).as_bytes();
    let mut header = Vec::with_capacity(256);
    header.extend_from_slice(&MAGIC);
    header.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    header.extend_from_slice(&A::KIND.code().to_le_bytes());
    header.extend_from_slice(&0u32.to_le_bytes()); // header length, patched below
    put_str(&mut header, &provenance.stage);
    header.extend_from_slice(&provenance.stage_version.to_le_bytes());
    header.extend_from_slice(&provenance.params_digest);
    header.extend_from_slice(&(provenance.inputs.len() as u16).to_le_bytes());
    for (name, digest) in &provenance.inputs {
        put_str(&mut header, name);
        header.extend_from_slice(digest);
    }
    header.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    header.extend_from_slice(&payload_digest);
    let header_len = (header.len() + 8) as u32;
    header[8..12].copy_from_slice(&header_len.to_le_bytes());
    let check = blake3::hash(&header);
    header.extend_from_slice(&check.as_bytes()[..8]);
    Ok((header, payload))
}

fn put_str(out: &mut Vec<u8>, s: &str) {
    let bytes = &s.as_bytes()[..s.len().min(u16::MAX as usize)];
    out.extend_from_slice(&(bytes.len() as u16).to_le_bytes());
    out.extend_from_slice(bytes);
}

/// A bounds-checked reader over the header bytes.
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
    path: &'a Path,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], Error> {
        if self.at + n > self.bytes.len() {
            return Err(Error::Truncated {
                path: self.path.to_path_buf(),
                what: "header",
                expected: (self.at + n) as u64,
                actual: self.bytes.len() as u64,
            });
        }
        let s = &self.bytes[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    fn u16(&mut self) -> Result<u16, Error> {
        Ok(u16::from_le_bytes(
            self.take(2)?.try_into().expect("2 bytes"),
        ))
    }
    fn u32(&mut self) -> Result<u32, Error> {
        Ok(u32::from_le_bytes(
            self.take(4)?.try_into().expect("4 bytes"),
        ))
    }
    fn u64(&mut self) -> Result<u64, Error> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }
    fn digest(&mut self) -> Result<Digest, Error> {
        Ok(self.take(32)?.try_into().expect("32 bytes"))
    }
    fn string(&mut self) -> Result<String, Error> {
        let n = self.u16()? as usize;
        let raw = self.take(n)?;
        String::from_utf8(raw.to_vec()).map_err(|_| Error::CorruptHeader {
            path: self.path.to_path_buf(),
            reason: "a name is not UTF-8".into(),
        })
    }
}

/// Parses and checks the header (magic, version, header checksum) without touching the
/// payload. `bytes` may be just a prefix of the file, as long as it holds the whole header.
pub fn parse_header(bytes: &[u8], path: &Path) -> Result<Header, Error> {
    let p = || path.to_path_buf();
    if bytes.len() < 4 || bytes[..4] != MAGIC {
        return Err(Error::NotAsfm { path: p() });
    }
    let mut c = Cursor { bytes, at: 4, path };
    let format_version = c.u16()?;
    if format_version > FORMAT_VERSION {
        return Err(Error::NewerFormat {
            path: p(),
            found: format_version,
            supported: FORMAT_VERSION,
        });
    }
    if format_version < FORMAT_VERSION {
        return Err(Error::OlderFormat {
            path: p(),
            found: format_version,
            supported: FORMAT_VERSION,
        });
    }
    let kind_code = c.u16()?;
    let header_len = c.u32()?;
    if (header_len as usize) < 12 + 8 {
        return Err(Error::CorruptHeader {
            path: p(),
            reason: format!("header length {header_len} is too small"),
        });
    }
    if header_len as usize > bytes.len() {
        return Err(Error::Truncated {
            path: p(),
            what: "header",
            expected: header_len as u64,
            actual: bytes.len() as u64,
        });
    }
    let body_end = header_len as usize - 8;
    let check = blake3::hash(&bytes[..body_end]);
    if check.as_bytes()[..8] != bytes[body_end..header_len as usize] {
        return Err(Error::CorruptHeader {
            path: p(),
            reason: "header checksum mismatch".into(),
        });
    }
    let kind = ArtifactKind::from_code(kind_code).ok_or_else(|| Error::CorruptHeader {
        path: p(),
        reason: format!("unknown artifact kind code {kind_code}"),
    })?;
    let mut c = Cursor {
        bytes: &bytes[..body_end],
        at: c.at,
        path,
    };
    let stage = c.string()?;
    let stage_version = c.u32()?;
    let params_digest = c.digest()?;
    let n_inputs = c.u16()?;
    let mut inputs = Vec::with_capacity(n_inputs as usize);
    for _ in 0..n_inputs {
        let name = c.string()?;
        inputs.push((name, c.digest()?));
    }
    let payload_len = c.u64()?;
    let payload_digest = c.digest()?;
    if c.at != body_end {
        return Err(Error::CorruptHeader {
            path: p(),
            reason: "header length disagrees with its fields".into(),
        });
    }
    Ok(Header {
        format_version,
        kind,
        provenance: Provenance {
            stage,
            stage_version,
            params_digest,
            inputs,
        },
        payload_len,
        payload_digest,
        header_len,
    })
}

/// Checks the header and payload bytes of a whole file and returns the header and payload.
fn verified_payload<'a>(bytes: &'a [u8], path: &Path) -> Result<(Header, &'a [u8]), Error> {
    let header = parse_header(bytes, path)?;
    let start = header.header_len as usize;
    let have = (bytes.len() - start) as u64;
    if have < header.payload_len {
        return Err(Error::Truncated {
            path: path.to_path_buf(),
            what: "payload",
            expected: header.payload_len,
            actual: have,
        });
    }
    if have > header.payload_len {
        return Err(Error::CorruptHeader {
            path: path.to_path_buf(),
            reason: format!("{} bytes follow the payload", have - header.payload_len),
        });
    }
    let payload = &bytes[start..];
    if *blake3::hash(payload).as_bytes() != header.payload_digest {
        return Err(Error::ChecksumMismatch {
            path: path.to_path_buf(),
        });
    }
    Ok((header, payload))
}

/// Decodes and validates an artifact from the bytes of a whole file; `path` is used in messages.
pub fn decode<A: Artifact>(bytes: &[u8], path: &Path) -> Result<(Header, A), Error> {
    let (header, payload) = verified_payload(bytes, path)?;
    if header.kind != A::KIND {
        return Err(Error::WrongKind {
            path: path.to_path_buf(),
            expected: A::KIND,
            found: header.kind,
        });
    }
    let (value, used): (A, usize) = bincode::serde::decode_from_slice(payload, bincode_config())
        .map_err(|e| Error::Decode {
            path: path.to_path_buf(),
            kind: A::KIND,
            reason: e.to_string(),
        })?;
    if used != payload.len() {
        return Err(Error::Decode {
            path: path.to_path_buf(),
            kind: A::KIND,
            reason: format!("{} bytes left after the value", payload.len() - used),
        });
    }
    value.validate().map_err(|source| Error::Invalid {
        path: path.to_path_buf(),
        source,
    })?;
    Ok((header, value))
}

/// Decodes any kind for inspection: checks everything but returns raw payload and header.
pub(crate) fn verified<'a>(bytes: &'a [u8], path: &Path) -> Result<(Header, &'a [u8]), Error> {
    verified_payload(bytes, path)
}

/// Reads, checks and decodes an artifact file.
pub fn read_artifact<A: Artifact>(path: &Path) -> Result<(Header, A), Error> {
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        action: "reading",
        source,
    })?;
    decode(&bytes, path)
}

/// Reads and checks only the header of an artifact file (cheap; for cache checks). The
/// payload checksum is not verified here.
pub fn read_header(path: &Path) -> Result<Header, Error> {
    use std::io::Read;
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        action: "reading",
        source,
    };
    let mut file = std::fs::File::open(path).map_err(io)?;
    let mut prefix = Vec::with_capacity(4096);
    Read::by_ref(&mut file)
        .take(64 * 1024)
        .read_to_end(&mut prefix)
        .map_err(io)?;
    parse_header(&prefix, path)
}

/// Encodes and atomically writes an artifact; returns its header.
pub fn write_artifact<A: Artifact>(
    path: &Path,
    value: &A,
    provenance: &Provenance,
) -> Result<Header, Error> {
    let (header_bytes, payload) = encode_parts(value, provenance)?;
    let header = parse_header(&header_bytes, path)?;
    atomic_write_parts(path, &[&header_bytes, &payload])?;
    Ok(header)
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, fsync, rename,
/// fsync of the folder. A crash leaves the old file or the new one, never a mix.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    atomic_write_parts(path, &[bytes])
}

/// [`atomic_write`] of the concatenation of `parts`.
fn atomic_write_parts(path: &Path, parts: &[&[u8]]) -> Result<(), Error> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "artifact".into());
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let io = |action, source| Error::Io {
        path: path.to_path_buf(),
        action,
        source,
    };
    let result = (|| {
        let mut file =
            std::fs::File::create(&tmp).map_err(|e| io("creating a temporary file", e))?;
        for bytes in parts {
            file.write_all(bytes).map_err(|e| io("writing", e))?;
        }
        file.sync_all().map_err(|e| io("syncing", e))?;
        drop(file);
        std::fs::rename(&tmp, path).map_err(|e| io("renaming into place", e))?;
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
