//! GSD trajectories (HOOMD-blue's binary format: file layer 2.1, `hoomd` schema 1.4), std only.
//!
//! GSD is what OVITO, MDAnalysis, mdtraj, freud and the `gsd` Python package read natively, so
//! it is the trajectory format of the engine. [`GsdWriter`] appends one frame per call to
//! [`GsdWriter::write_frame`]; [`GsdReader`] reads chunks back (for tests, for resuming, and for
//! quick checks without Python).
//!
//! # File layout (all little-endian)
//!
//! * a 256-byte header: magic, the location and length of the index and of the namelist,
//!   schema and file versions, application and schema names;
//! * data chunks, each a raw `N × M` array of one element type;
//! * the index: 32-byte entries `(frame, N, location, M, name id, type, flags)`, sorted by
//!   `(frame, id)` over the whole file;
//! * the namelist: NUL-terminated chunk names, an extra NUL, zero padding to 64-byte segments.
//!
//! # Crash safety
//!
//! The header is the only commit point. A frame's chunks are appended at the end of the file,
//! its index entries go either into spare index slots that no header counts yet or into a
//! fresh, larger copy of the index appended at the end (the index is over-allocated and doubled
//! as libgsd does), the data are synced, and only then is the header rewritten (one 256-byte
//! write) to count the new entries, and synced again. Nothing a committed header refers to is
//! ever overwritten, so a run killed at any point leaves a file that opens with every frame
//! whose [`GsdWriter::write_frame`] returned, and [`GsdWriter::append`] continues it. A file
//! this writer made is continued as the writer would have continued it without the kill — its
//! index back in the region that writer would be using, the spare slots zero, nothing after the
//! end — so a resumed run's trajectory has the bytes of one never interrupted.
//!
//! The header's `index_allocated_entries` counts exactly the committed entries; the spare slots
//! lie physically after them. libgsd treats such an index as full, which is valid (it grows the
//! index by copying when it appends to the file itself).
//!
//! # What a frame holds
//!
//! Every frame holds all of `configuration/{step,box,dimensions}`,
//! `particles/{N,types,typeid,mass,body,position,velocity,image}` and
//! `bonds/{N,types,typeid,group}`, so no reader ever falls back to frame 0 for data that
//! changed (the bond set changes every frame in our runs). Particles are written in tag order,
//! so particle `n` of every frame is the same particle whatever the storage order. Positions
//! are shifted by −L/2 into HOOMD's box `[−L/2, L/2)`; image counts stay those of the engine,
//! so the unwrapped positions in the file are the engine's translated by −L/2. Under
//! Lees–Edwards shear the box is written with the tilt factor xz = δ/Lz (δ the strain offset):
//! HOOMD's third box vector is then (δ, 0, Lz), the engine's image lattice, so a reader that
//! unwraps with the box vectors gets the engine's unwrapped positions.

use crate::particles::NO_BODY;
use crate::system::System;
use std::fs::{File, OpenOptions};
use std::io::{self, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// GSD chunk element types: the `type` byte of an index entry.
pub mod chunk_type {
    /// Unsigned 8-bit integer.
    pub const UINT8: u8 = 1;
    /// Unsigned 16-bit integer.
    pub const UINT16: u8 = 2;
    /// Unsigned 32-bit integer.
    pub const UINT32: u8 = 3;
    /// Unsigned 64-bit integer.
    pub const UINT64: u8 = 4;
    /// Signed 8-bit integer (also what `gsd.hoomd` uses for type-name arrays).
    pub const INT8: u8 = 5;
    /// Signed 16-bit integer.
    pub const INT16: u8 = 6;
    /// Signed 32-bit integer.
    pub const INT32: u8 = 7;
    /// Signed 64-bit integer.
    pub const INT64: u8 = 8;
    /// 32-bit float.
    pub const FLOAT: u8 = 9;
    /// 64-bit float.
    pub const DOUBLE: u8 = 10;
    /// Character (GSD ≥ 3 libraries only; for strings).
    pub const CHARACTER: u8 = 11;
}

/// Size in bytes of one element of GSD type `type_id`, or `None` for an unknown type.
pub fn type_size(type_id: u8) -> Option<u64> {
    match type_id {
        1 | 5 | 11 => Some(1),
        2 | 6 => Some(2),
        3 | 7 | 9 => Some(4),
        4 | 8 | 10 => Some(8),
        _ => None,
    }
}

/// One chunk as stored: `(type id, N, M, raw little-endian bytes)`, row-major `N × M`.
pub type RawChunk = (u8, u64, u32, Vec<u8>);

const MAGIC: u64 = 0x65DF_65DF_65DF_65DF;
const HEADER_SIZE: u64 = 256;
const ENTRY_SIZE: u64 = 32;
const NAME_SEGMENT: u64 = 64;
/// Index slots allocated when the index first moves to the end of the file.
const INITIAL_INDEX_CAPACITY: u64 = 256;
const GSD_VERSION: u32 = (2 << 16) | 1;
const SCHEMA_VERSION: u32 = (1 << 16) | 4;
const SCHEMA: &str = "hoomd";
/// Every chunk a frame holds, in namelist order (so a frame's entries are written sorted).
const CHUNK_NAMES: [&str; 15] = [
    "configuration/step",
    "configuration/box",
    "configuration/dimensions",
    "particles/N",
    "particles/types",
    "particles/typeid",
    "particles/mass",
    "particles/body",
    "particles/position",
    "particles/velocity",
    "particles/image",
    "bonds/N",
    "bonds/types",
    "bonds/typeid",
    "bonds/group",
];

#[derive(Clone, Debug)]
struct Header {
    index_location: u64,
    index_allocated_entries: u64,
    namelist_location: u64,
    namelist_allocated_entries: u64,
    schema_version: u32,
    gsd_version: u32,
    application: [u8; 64],
    schema: [u8; 64],
}

impl Header {
    fn to_bytes(&self) -> [u8; HEADER_SIZE as usize] {
        let mut b = [0u8; HEADER_SIZE as usize];
        b[0..8].copy_from_slice(&MAGIC.to_le_bytes());
        b[8..16].copy_from_slice(&self.index_location.to_le_bytes());
        b[16..24].copy_from_slice(&self.index_allocated_entries.to_le_bytes());
        b[24..32].copy_from_slice(&self.namelist_location.to_le_bytes());
        b[32..40].copy_from_slice(&self.namelist_allocated_entries.to_le_bytes());
        b[40..44].copy_from_slice(&self.schema_version.to_le_bytes());
        b[44..48].copy_from_slice(&self.gsd_version.to_le_bytes());
        b[48..112].copy_from_slice(&self.application);
        b[112..176].copy_from_slice(&self.schema);
        b
    }

    fn parse(b: &[u8; HEADER_SIZE as usize]) -> (u64, Self) {
        let u64_at = |o: usize| u64::from_le_bytes(b[o..o + 8].try_into().unwrap());
        let u32_at = |o: usize| u32::from_le_bytes(b[o..o + 4].try_into().unwrap());
        let header = Self {
            index_location: u64_at(8),
            index_allocated_entries: u64_at(16),
            namelist_location: u64_at(24),
            namelist_allocated_entries: u64_at(32),
            schema_version: u32_at(40),
            gsd_version: u32_at(44),
            application: b[48..112].try_into().unwrap(),
            schema: b[112..176].try_into().unwrap(),
        };
        (u64_at(0), header)
    }
}

/// A fixed 64-byte, NUL-terminated string field (truncated at a character boundary).
fn fixed_string(s: &str) -> [u8; 64] {
    let mut end = s.len().min(63);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    let mut b = [0u8; 64];
    b[..end].copy_from_slice(&s.as_bytes()[..end]);
    b
}

fn c_string(b: &[u8]) -> String {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    String::from_utf8_lossy(&b[..end]).into_owned()
}

#[derive(Clone, Copy, Debug)]
struct Entry {
    frame: u64,
    n: u64,
    location: u64,
    m: u32,
    id: u16,
    type_id: u8,
    flags: u8,
}

impl Entry {
    fn to_bytes(self) -> [u8; ENTRY_SIZE as usize] {
        let mut b = [0u8; ENTRY_SIZE as usize];
        b[0..8].copy_from_slice(&self.frame.to_le_bytes());
        b[8..16].copy_from_slice(&self.n.to_le_bytes());
        b[16..24].copy_from_slice(&self.location.to_le_bytes());
        b[24..28].copy_from_slice(&self.m.to_le_bytes());
        b[28..30].copy_from_slice(&self.id.to_le_bytes());
        b[30] = self.type_id;
        b[31] = self.flags;
        b
    }

    fn parse(b: &[u8]) -> Self {
        Self {
            frame: u64::from_le_bytes(b[0..8].try_into().unwrap()),
            n: u64::from_le_bytes(b[8..16].try_into().unwrap()),
            location: u64::from_le_bytes(b[16..24].try_into().unwrap()),
            m: u32::from_le_bytes(b[24..28].try_into().unwrap()),
            id: u16::from_le_bytes(b[28..30].try_into().unwrap()),
            type_id: b[30],
            flags: b[31],
        }
    }

    /// Bytes of data, if the type is known and the size does not overflow.
    fn data_len(&self) -> Option<u64> {
        self.n.checked_mul(self.m as u64)?.checked_mul(type_size(self.type_id)?)
    }
}

/// The namelist block for `names`: NUL-terminated names, an extra NUL, padded to 64 bytes.
fn namelist_bytes(names: &[String]) -> Vec<u8> {
    let mut b = Vec::new();
    for n in names {
        b.extend_from_slice(n.as_bytes());
        b.push(0);
    }
    b.push(0);
    b.resize(b.len().div_ceil(NAME_SEGMENT as usize) * NAME_SEGMENT as usize, 0);
    b
}

fn corrupt(path: &Path, what: impl std::fmt::Display) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, format!("{}: not a valid GSD file: {what}", path.display()))
}

fn read_at(file: &File, offset: u64, buf: &mut [u8]) -> io::Result<()> {
    let mut f = file;
    f.seek(SeekFrom::Start(offset))?;
    f.read_exact(buf)
}

fn write_at(file: &File, offset: u64, buf: &[u8]) -> io::Result<()> {
    let mut f = file;
    f.seek(SeekFrom::Start(offset))?;
    f.write_all(buf)
}

/// What a committed header describes, validated.
struct Layout {
    header: Header,
    names: Vec<String>,
    entries: Vec<Entry>,
    frames: u64,
    /// End of the last byte anything committed refers to.
    extent: u64,
}

/// Reads and checks the header, namelist and index of `file`, the way libgsd does and a little
/// more strictly (entries must be sorted, data inside the file). Never panics on bad input.
fn parse_layout(file: &File, path: &Path) -> io::Result<Layout> {
    let size = file.metadata()?.len();
    if size < HEADER_SIZE {
        return Err(corrupt(path, format!("the file is {size} bytes, shorter than the 256-byte header")));
    }
    let mut hb = [0u8; HEADER_SIZE as usize];
    read_at(file, 0, &mut hb)?;
    let (magic, header) = Header::parse(&hb);
    if magic != MAGIC {
        return Err(corrupt(path, format!("bad magic number {magic:#018x}")));
    }
    if header.gsd_version >> 16 != 2 {
        return Err(corrupt(
            path,
            format!(
                "file layer version {}.{} (only 2.x is supported)",
                header.gsd_version >> 16,
                header.gsd_version & 0xffff
            ),
        ));
    }
    let block_end = |loc: u64, count: u64, unit: u64| count.checked_mul(unit).and_then(|b| b.checked_add(loc));

    if header.namelist_allocated_entries == 0 {
        return Err(corrupt(path, "the header gives the namelist no space"));
    }
    if header.index_allocated_entries == 0 {
        return Err(corrupt(path, "the header gives the index no entries"));
    }
    // Namelist.
    let nl_end = block_end(header.namelist_location, header.namelist_allocated_entries, NAME_SEGMENT)
        .filter(|&e| e <= size && header.namelist_location >= HEADER_SIZE)
        .ok_or_else(|| {
            corrupt(
                path,
                format!(
                    "namelist of {} segments at {} does not lie inside the file ({size} bytes)",
                    header.namelist_allocated_entries, header.namelist_location
                ),
            )
        })?;
    let mut nl = vec![0u8; (nl_end - header.namelist_location) as usize];
    read_at(file, header.namelist_location, &mut nl)?;
    if nl.last() != Some(&0) {
        return Err(corrupt(path, "the namelist does not end in a NUL byte"));
    }
    let mut names = Vec::new();
    let mut start = 0;
    while start < nl.len() && nl[start] != 0 {
        let len = nl[start..].iter().position(|&c| c == 0).expect("namelist ends in NUL");
        names.push(String::from_utf8_lossy(&nl[start..start + len]).into_owned());
        start += len + 1;
    }
    if names.len() > u16::MAX as usize {
        return Err(corrupt(path, format!("{} chunk names (at most 65535 allowed)", names.len())));
    }

    // Index.
    let alloc = header.index_allocated_entries;
    let index_end = block_end(header.index_location, alloc, ENTRY_SIZE)
        .filter(|&e| e <= size && header.index_location >= HEADER_SIZE)
        .ok_or_else(|| {
            corrupt(
                path,
                format!(
                    "index of {alloc} entries at {} does not lie inside the file ({size} bytes); \
                     the file is truncated or its header is damaged",
                    header.index_location
                ),
            )
        })?;
    let mut ib = vec![0u8; (index_end - header.index_location) as usize];
    read_at(file, header.index_location, &mut ib)?;
    let mut entries: Vec<Entry> = Vec::new();
    let mut extent = nl_end.max(index_end);
    for (k, raw) in ib.chunks_exact(ENTRY_SIZE as usize).enumerate() {
        let e = Entry::parse(raw);
        if e.location == 0 {
            break;
        }
        let end = e.data_len().and_then(|l| l.checked_add(e.location));
        let problem = if type_size(e.type_id).is_none() {
            Some(format!("unknown element type {}", e.type_id))
        } else if e.flags != 0 {
            Some(format!("flags {} (must be 0)", e.flags))
        } else if e.id as usize >= names.len() {
            Some(format!("name id {} but only {} names", e.id, names.len()))
        } else if e.frame >= alloc {
            Some(format!("frame {} not below the index length {alloc}", e.frame))
        } else if e.m == 0 {
            Some("M = 0".to_string())
        } else if e.data_len().is_none() {
            Some(format!("chunk size {} x {} overflows", e.n, e.m))
        } else if e.location < HEADER_SIZE || end.is_none_or(|end| end > size) {
            let len = e.data_len().unwrap_or(0);
            Some(format!("{len} bytes of data at {} lie outside the file ({size} bytes)", e.location))
        } else if entries.last().is_some_and(|p| (p.frame, p.id) >= (e.frame, e.id)) {
            Some("index not sorted by (frame, name)".to_string())
        } else {
            None
        };
        if let Some(p) = problem {
            return Err(corrupt(path, format!("index entry {k}: {p}; the file is truncated or damaged")));
        }
        extent = extent.max(end.unwrap_or(0));
        entries.push(e);
    }
    let frames = entries.last().map_or(0, |e| e.frame + 1);
    Ok(Layout { header, names, entries, frames, extent })
}

/// Reads GSD files: frame count, chunk names, and chunks as raw bytes or typed arrays.
///
/// Used by the tests and by [`GsdWriter::append`]'s callers to check what a trajectory holds
/// without Python. Handles GSD 2.x files (any schema); every malformed file gives an
/// [`io::ErrorKind::InvalidData`] error naming the problem.
pub struct GsdReader {
    file: File,
    path: PathBuf,
    layout: Layout,
}

impl GsdReader {
    /// Opens `path` and validates its header, namelist and index.
    pub fn open(path: impl AsRef<Path>) -> io::Result<Self> {
        let path = path.as_ref().to_path_buf();
        let file = File::open(&path)?;
        let layout = parse_layout(&file, &path)?;
        Ok(Self { file, path, layout })
    }

    /// Number of complete frames.
    pub fn frames(&self) -> u64 {
        self.layout.frames
    }

    /// The application name in the header.
    pub fn application(&self) -> String {
        c_string(&self.layout.header.application)
    }

    /// The schema name in the header (`hoomd` for trajectories).
    pub fn schema(&self) -> String {
        c_string(&self.layout.header.schema)
    }

    /// Schema version as (major, minor).
    pub fn schema_version(&self) -> (u16, u16) {
        let v = self.layout.header.schema_version;
        ((v >> 16) as u16, v as u16)
    }

    /// File layer version as (major, minor).
    pub fn gsd_version(&self) -> (u16, u16) {
        let v = self.layout.header.gsd_version;
        ((v >> 16) as u16, v as u16)
    }

    /// Names of the chunks stored in `frame`, in index order.
    pub fn chunk_names(&self, frame: u64) -> Vec<&str> {
        let es = &self.layout.entries;
        let start = es.partition_point(|e| e.frame < frame);
        es[start..].iter().take_while(|e| e.frame == frame).map(|e| self.layout.names[e.id as usize].as_str()).collect()
    }

    /// The chunk `name` of `frame` as `(type id, N, M, bytes)`, or `None` if that frame does not
    /// store it (no fallback to frame 0: this writer stores every chunk in every frame).
    pub fn read_chunk(&self, frame: u64, name: &str) -> io::Result<Option<RawChunk>> {
        let Some(id) = self.layout.names.iter().position(|n| n == name) else { return Ok(None) };
        let key = (frame, id as u16);
        let Ok(k) = self.layout.entries.binary_search_by(|e| (e.frame, e.id).cmp(&key)) else { return Ok(None) };
        let e = self.layout.entries[k];
        // Validated at open: the data lie inside the file.
        let mut data = vec![0u8; e.data_len().unwrap_or(0) as usize];
        read_at(&self.file, e.location, &mut data)?;
        Ok(Some((e.type_id, e.n, e.m, data)))
    }

    fn read_typed<T, const W: usize>(
        &self,
        frame: u64,
        name: &str,
        want: u8,
        conv: fn([u8; W]) -> T,
    ) -> io::Result<Option<Vec<T>>> {
        let Some((ty, _, _, data)) = self.read_chunk(frame, name)? else { return Ok(None) };
        if ty != want {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!(
                    "{}: chunk {name} of frame {frame} has element type {ty}, expected {want}",
                    self.path.display()
                ),
            ));
        }
        Ok(Some(data.chunks_exact(W).map(|c| conv(c.try_into().unwrap())).collect()))
    }

    /// A `uint8` chunk, flattened row-major.
    pub fn read_u8(&self, frame: u64, name: &str) -> io::Result<Option<Vec<u8>>> {
        self.read_typed(frame, name, chunk_type::UINT8, |b: [u8; 1]| b[0])
    }

    /// A `uint32` chunk, flattened row-major.
    pub fn read_u32(&self, frame: u64, name: &str) -> io::Result<Option<Vec<u32>>> {
        self.read_typed(frame, name, chunk_type::UINT32, u32::from_le_bytes)
    }

    /// A `uint64` chunk, flattened row-major.
    pub fn read_u64(&self, frame: u64, name: &str) -> io::Result<Option<Vec<u64>>> {
        self.read_typed(frame, name, chunk_type::UINT64, u64::from_le_bytes)
    }

    /// An `int32` chunk, flattened row-major.
    pub fn read_i32(&self, frame: u64, name: &str) -> io::Result<Option<Vec<i32>>> {
        self.read_typed(frame, name, chunk_type::INT32, i32::from_le_bytes)
    }

    /// A `float` chunk, flattened row-major.
    pub fn read_f32(&self, frame: u64, name: &str) -> io::Result<Option<Vec<f32>>> {
        self.read_typed(frame, name, chunk_type::FLOAT, f32::from_le_bytes)
    }

    /// A type-name chunk (`N` rows of `M` NUL-padded bytes, as `particles/types`).
    pub fn read_strings(&self, frame: u64, name: &str) -> io::Result<Option<Vec<String>>> {
        let Some((ty, _, m, data)) = self.read_chunk(frame, name)? else { return Ok(None) };
        if type_size(ty) != Some(1) {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!("{}: chunk {name} of frame {frame} has element type {ty}, not bytes", self.path.display()),
            ));
        }
        Ok(Some(data.chunks_exact(m as usize).map(c_string).collect()))
    }

    /// The `configuration/step` of `frame`.
    pub fn step(&self, frame: u64) -> io::Result<Option<u64>> {
        Ok(self.read_u64(frame, "configuration/step")?.and_then(|v| v.first().copied()))
    }
}

/// The index region and the end of the file an unbroken [`GsdWriter`] would have after writing
/// the committed frames of `layout`, replayed from the sizes of their chunks; None when the file
/// is not laid out as that writer lays it out (another writer made it, or an older version of
/// this one resumed it), which the caller then continues without reproducing the layout.
fn replay(layout: &Layout) -> Option<(Option<Region>, u64)> {
    let names: Vec<String> = CHUNK_NAMES.iter().map(|s| s.to_string()).collect();
    let nl = namelist_bytes(&names).len() as u64;
    if layout.names != names
        || layout.header.namelist_location != HEADER_SIZE
        || layout.header.namelist_allocated_entries * NAME_SEGMENT != nl
    {
        return None;
    }
    let mut end = HEADER_SIZE + nl + ENTRY_SIZE;
    let mut region: Option<Region> = None;
    let mut done = 0u64;
    let mut k = 0;
    for frame in 0..layout.frames {
        let mut chunks: Vec<&Entry> = layout.entries[k..].iter().take_while(|e| e.frame == frame).collect();
        k += chunks.len();
        chunks.sort_by_key(|e| e.location);
        let mut pos = end;
        for e in chunks.iter() {
            if e.location != pos {
                return None;
            }
            pos += e.data_len()?;
        }
        let total = done + chunks.len() as u64;
        if region.is_none_or(|r| r.capacity < total) {
            let r = Region { location: pos, capacity: (2 * total).max(INITIAL_INDEX_CAPACITY) };
            pos = r.location + r.capacity * ENTRY_SIZE;
            region = Some(r);
        }
        end = end.max(pos);
        done = total;
    }
    (k == layout.entries.len()).then_some((region, end))
}

/// Spare index slots owned by the writer: `capacity` entries at `location`, of which the first
/// `GsdWriter::entries` are committed and the rest counted by no header.
#[derive(Clone, Copy, Debug)]
struct Region {
    location: u64,
    capacity: u64,
}

/// Appends frames of a [`System`] to a GSD file, crash-safely (see the module docs).
///
/// Why its own writer: no Rust GSD crate exists, and the format's file layer is small.
pub struct GsdWriter {
    file: File,
    path: PathBuf,
    header: Header,
    names: Vec<String>,
    names_dirty: bool,
    entries: u64,
    frames: u64,
    region: Option<Region>,
    end: u64,
    broken: bool,
    scratch: Vec<u8>,
}

impl GsdWriter {
    /// Creates (or truncates) `path` as an empty `hoomd`-schema 1.4 GSD 2.1 file written by
    /// `application` (truncated to 63 bytes).
    pub fn create(path: impl AsRef<Path>, application: &str) -> io::Result<Self> {
        let path = path.as_ref().to_path_buf();
        let file = OpenOptions::new().read(true).write(true).create(true).truncate(true).open(&path)?;
        let names: Vec<String> = CHUNK_NAMES.iter().map(|s| s.to_string()).collect();
        let nl = namelist_bytes(&names);
        // One zero index entry: libgsd wants a non-empty index even with no frames.
        let index_location = HEADER_SIZE + nl.len() as u64;
        let header = Header {
            index_location,
            index_allocated_entries: 1,
            namelist_location: HEADER_SIZE,
            namelist_allocated_entries: nl.len() as u64 / NAME_SEGMENT,
            schema_version: SCHEMA_VERSION,
            gsd_version: GSD_VERSION,
            application: fixed_string(application),
            schema: fixed_string(SCHEMA),
        };
        let mut bytes = header.to_bytes().to_vec();
        bytes.extend_from_slice(&nl);
        bytes.extend_from_slice(&[0u8; ENTRY_SIZE as usize]);
        write_at(&file, 0, &bytes)?;
        file.sync_data()?;
        Ok(Self {
            file,
            path,
            header,
            names,
            names_dirty: false,
            entries: 0,
            frames: 0,
            region: None,
            end: bytes.len() as u64,
            broken: false,
            scratch: Vec::new(),
        })
    }

    /// Opens an existing `hoomd`-schema GSD 2.x file (such as one this writer made) to add
    /// frames after its last complete one, dropping whatever a killed writer left after it.
    ///
    /// Errors (never panics) if the file is not a valid GSD file, for instance if its index
    /// is truncated or damaged.
    pub fn append(path: impl AsRef<Path>) -> io::Result<Self> {
        Self::open_existing(path.as_ref(), None)
    }

    /// As [`Self::append`], but first discards every frame from index `keep` on, so that a run
    /// resumed from a checkpoint older than the trajectory's end does not repeat steps.
    /// Errors if the file has fewer than `keep` frames.
    pub fn append_keeping(path: impl AsRef<Path>, keep: u64) -> io::Result<Self> {
        Self::open_existing(path.as_ref(), Some(keep))
    }

    fn open_existing(path: &Path, keep: Option<u64>) -> io::Result<Self> {
        let file = OpenOptions::new().read(true).write(true).open(path)?;
        let mut layout = parse_layout(&file, path)?;
        let schema = c_string(&layout.header.schema);
        if schema != SCHEMA {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!(
                    "{}: GSD schema `{schema}`, not `{SCHEMA}`: refusing to append trajectory frames",
                    path.display()
                ),
            ));
        }
        if let Some(keep) = keep {
            if keep > layout.frames {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidInput,
                    format!("{}: cannot keep {keep} frames, the file has only {}", path.display(), layout.frames),
                ));
            }
            if keep < layout.frames {
                let n = layout.entries.partition_point(|e| e.frame < keep);
                layout.entries.truncate(n);
                layout.frames = keep;
                // Counting fewer entries is the commit (one header write). An empty index
                // keeps one zero slot, as libgsd requires.
                layout.header.index_allocated_entries = (n as u64).max(1);
                if n == 0 {
                    write_at(&file, layout.header.index_location, &[0u8; ENTRY_SIZE as usize])?;
                    file.sync_data()?;
                }
                write_at(&file, 0, &layout.header.to_bytes())?;
                file.sync_data()?;
                let ends = layout.entries.iter().map(|e| e.location + e.data_len().unwrap_or(0));
                layout.extent = ends
                    .chain([
                        layout.header.index_location + layout.header.index_allocated_entries * ENTRY_SIZE,
                        layout.header.namelist_location + layout.header.namelist_allocated_entries * NAME_SEGMENT,
                    ])
                    .max()
                    .unwrap_or(HEADER_SIZE);
            }
        }
        // A file this writer made without a break is put back in the state an unbroken writer
        // would have left after its `frames` frames, bytes and spare index slots included, so
        // the frames appended next land where they would have: a resumed run writes the same
        // bytes as one never killed.
        if let Some((region, end)) = replay(&layout) {
            return Self::continue_as_unbroken(file, path, layout, region, end);
        }
        // Otherwise bytes after the committed extent belong to no frame: a frame a killed
        // writer did not finish, or spare index slots. Drop them.
        file.set_len(layout.extent)?;
        Ok(Self {
            file,
            path: path.to_path_buf(),
            header: layout.header,
            names: layout.names,
            names_dirty: false,
            entries: layout.entries.len() as u64,
            frames: layout.frames,
            region: None,
            end: layout.extent,
            broken: false,
            scratch: Vec::new(),
        })
    }

    /// Makes the file what an unbroken writer of its committed frames would have left: their
    /// index entries in the index `region` that writer would be using, its spare slots zero, the
    /// header counting the entries there, nothing after `end`. Crash-safe in this order: the
    /// entries go where no committed header points (or are the same bytes), then the header
    /// commits them, and only then are slots the new header does not count cleared.
    fn continue_as_unbroken(
        file: File,
        path: &Path,
        layout: Layout,
        region: Option<Region>,
        end: u64,
    ) -> io::Result<Self> {
        let n = layout.entries.len() as u64;
        let mut header = layout.header.clone();
        match region {
            Some(r) => {
                let mut ib = Vec::with_capacity(layout.entries.len() * ENTRY_SIZE as usize);
                for e in &layout.entries {
                    ib.extend_from_slice(&e.to_bytes());
                }
                write_at(&file, r.location, &ib)?;
                file.sync_data()?;
                header.index_location = r.location;
                header.index_allocated_entries = n;
            }
            None => {
                // No frame: the single zero slot `create` writes after the namelist.
                header.index_location = HEADER_SIZE + header.namelist_allocated_entries * NAME_SEGMENT;
                header.index_allocated_entries = 1;
            }
        }
        write_at(&file, 0, &header.to_bytes())?;
        file.sync_data()?;
        let spare = match region {
            Some(r) => (r.location + n * ENTRY_SIZE, (r.capacity - n) * ENTRY_SIZE),
            None => (header.index_location, ENTRY_SIZE),
        };
        let zeros = vec![0u8; 1 << 16];
        let mut cleared = 0;
        while cleared < spare.1 {
            let len = (spare.1 - cleared).min(zeros.len() as u64);
            write_at(&file, spare.0 + cleared, &zeros[..len as usize])?;
            cleared += len;
        }
        file.set_len(end)?;
        file.sync_data()?;
        Ok(Self {
            file,
            path: path.to_path_buf(),
            header,
            names: layout.names,
            names_dirty: false,
            entries: n,
            frames: layout.frames,
            region,
            end,
            broken: false,
            scratch: Vec::new(),
        })
    }

    /// Number of frames in the file.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// The file written to.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn name_id(&mut self, name: &str) -> io::Result<u16> {
        if let Some(k) = self.names.iter().position(|n| n == name) {
            return Ok(k as u16);
        }
        if self.names.len() >= u16::MAX as usize {
            return Err(io::Error::other(format!("{}: the GSD namelist is full", self.path.display())));
        }
        self.names.push(name.to_string());
        self.names_dirty = true;
        Ok((self.names.len() - 1) as u16)
    }

    /// Appends one frame: `step`, the box, and every particle (in tag order) and bond of
    /// `sys`; `bond_type_names` names the bond types (one per entry of `sys.bonds.types()`).
    ///
    /// When this returns `Ok`, the frame is on disk (synced) and counted by the header. On an
    /// error the file still holds exactly the earlier frames.
    pub fn write_frame(&mut self, step: u64, sys: &System, bond_type_names: &[impl AsRef<str>]) -> io::Result<()> {
        if self.broken {
            return Err(io::Error::other(format!(
                "{}: an earlier header update failed; reopen the file with GsdWriter::append",
                self.path.display()
            )));
        }
        let invalid = |msg: String| io::Error::new(io::ErrorKind::InvalidInput, msg);
        if bond_type_names.len() != sys.bonds.types().len() {
            return Err(invalid(format!(
                "{} bond type names given for {} bond types",
                bond_type_names.len(),
                sys.bonds.types().len()
            )));
        }
        let p = &sys.particles;
        let n = p.len();
        u32::try_from(n).map_err(|_| invalid(format!("{n} particles do not fit GSD's 32-bit particles/N")))?;
        if let Some(&b) = p.body.iter().find(|&&b| b != NO_BODY && b > i32::MAX as u32) {
            return Err(invalid(format!("rigid body index {b} does not fit GSD's 32-bit particles/body")));
        }

        let mut buf = std::mem::take(&mut self.scratch);
        let written = self.write_chunks(&mut buf, step, sys, bond_type_names);
        buf.clear();
        self.scratch = buf;
        let (mut pending, data_end) = written?;
        pending.sort_by_key(|e| e.id);
        self.commit(pending, data_end)
    }

    /// Appends the data chunks of one frame at the end of the file; returns their index
    /// entries and the end of the data.
    fn write_chunks(
        &mut self,
        buf: &mut Vec<u8>,
        step: u64,
        sys: &System,
        bond_type_names: &[impl AsRef<str>],
    ) -> io::Result<(Vec<Entry>, u64)> {
        use chunk_type::*;
        let p = &sys.particles;
        let (n, nb) = (p.len() as u64, sys.bonds.len() as u64);
        let l = sys.bx.lengths();
        let lf = l.map(|x| x as f32);
        let by_tag = (0..p.len() as u32).map(|t| p.index_of(t));
        let mut sink = Sink { frame: self.frames, pos: self.end, pending: Vec::with_capacity(CHUNK_NAMES.len()) };
        self.file.seek(SeekFrom::Start(self.end))?;

        buf.extend_from_slice(&step.to_le_bytes());
        sink.put(self, buf, "configuration/step", UINT64, 1, 1)?;
        let xz = (sys.bx.shear_offset() / l[2]) as f32;
        for x in [lf[0], lf[1], lf[2], 0.0, xz, 0.0] {
            buf.extend_from_slice(&x.to_le_bytes());
        }
        sink.put(self, buf, "configuration/box", FLOAT, 6, 1)?;
        buf.push(3);
        sink.put(self, buf, "configuration/dimensions", UINT8, 1, 1)?;

        buf.extend_from_slice(&(n as u32).to_le_bytes());
        sink.put(self, buf, "particles/N", UINT32, 1, 1)?;
        let (rows, m) = name_array(buf, sys.types.iter().map(|t| t.name.as_str()));
        sink.put(self, buf, "particles/types", INT8, rows, m)?;
        for i in by_tag.clone() {
            buf.extend_from_slice(&(p.kind[i] as u32).to_le_bytes());
        }
        sink.put(self, buf, "particles/typeid", UINT32, n, 1)?;
        for i in by_tag.clone() {
            buf.extend_from_slice(&(sys.types[p.kind[i] as usize].mass as f32).to_le_bytes());
        }
        sink.put(self, buf, "particles/mass", FLOAT, n, 1)?;
        for i in by_tag.clone() {
            let b = if p.body[i] == NO_BODY { -1 } else { p.body[i] as i32 };
            buf.extend_from_slice(&b.to_le_bytes());
        }
        sink.put(self, buf, "particles/body", INT32, n, 1)?;
        let mut images = Vec::with_capacity(p.len());
        let mut velocities = Vec::with_capacity(p.len());
        for i in by_tag {
            // Positions may lie slightly outside the box between neighbour-list rebuilds; the
            // box wraps them (across the sheared boundary also shifting x and the velocity).
            let (mut r, mut img, mut v) = (p.pos[i], p.image[i], p.vel[i]);
            sys.bx.wrap(&mut r, &mut img, &mut v);
            let (r, img) = hoomd_position(r, img, l, lf, sys.bx.shear_offset());
            for x in r {
                buf.extend_from_slice(&x.to_le_bytes());
            }
            images.push(img);
            velocities.push(v);
        }
        sink.put(self, buf, "particles/position", FLOAT, n, 3)?;
        for v in velocities {
            for x in v {
                buf.extend_from_slice(&(x as f32).to_le_bytes());
            }
        }
        sink.put(self, buf, "particles/velocity", FLOAT, n, 3)?;
        for img in images {
            for x in img {
                buf.extend_from_slice(&x.to_le_bytes());
            }
        }
        sink.put(self, buf, "particles/image", INT32, n, 3)?;

        buf.extend_from_slice(&(nb as u32).to_le_bytes());
        sink.put(self, buf, "bonds/N", UINT32, 1, 1)?;
        let (rows, m) = name_array(buf, bond_type_names.iter().map(|s| s.as_ref()));
        sink.put(self, buf, "bonds/types", INT8, rows, m)?;
        for b in sys.bonds.list() {
            buf.extend_from_slice(&(b.kind as u32).to_le_bytes());
        }
        sink.put(self, buf, "bonds/typeid", UINT32, nb, 1)?;
        for b in sys.bonds.list() {
            buf.extend_from_slice(&b.a.to_le_bytes());
            buf.extend_from_slice(&b.b.to_le_bytes());
        }
        sink.put(self, buf, "bonds/group", UINT32, nb, 2)?;
        Ok((sink.pending, sink.pos))
    }

    /// Writes the namelist (if it grew) and the index entries of a frame whose data end at
    /// `pos`, syncs, and rewrites the header.
    fn commit(&mut self, pending: Vec<Entry>, mut pos: u64) -> io::Result<()> {
        let mut header = self.header.clone();
        if self.names_dirty {
            let nl = namelist_bytes(&self.names);
            write_at(&self.file, pos, &nl)?;
            header.namelist_location = pos;
            header.namelist_allocated_entries = nl.len() as u64 / NAME_SEGMENT;
            pos += nl.len() as u64;
        }
        let mut ib = Vec::with_capacity(pending.len() * ENTRY_SIZE as usize);
        for e in &pending {
            ib.extend_from_slice(&e.to_bytes());
        }
        let total = self.entries + pending.len() as u64;
        let region = match self.region {
            Some(r) if r.capacity >= total => {
                write_at(&self.file, r.location + self.entries * ENTRY_SIZE, &ib)?;
                r
            }
            _ => {
                // Move the index to the end of the file with room to grow.
                let r = Region { location: pos, capacity: (2 * total).max(INITIAL_INDEX_CAPACITY) };
                let old = self.header.index_location;
                let mut copied = 0;
                let mut chunk = vec![0u8; 1 << 16];
                while copied < self.entries * ENTRY_SIZE {
                    let len = (self.entries * ENTRY_SIZE - copied).min(chunk.len() as u64) as usize;
                    read_at(&self.file, old + copied, &mut chunk[..len])?;
                    write_at(&self.file, r.location + copied, &chunk[..len])?;
                    copied += len as u64;
                }
                write_at(&self.file, r.location + copied, &ib)?;
                self.file.set_len(r.location + r.capacity * ENTRY_SIZE)?;
                pos = r.location + r.capacity * ENTRY_SIZE;
                r
            }
        };
        self.file.sync_data()?;
        header.index_location = region.location;
        header.index_allocated_entries = total;
        // The commit point. If this write fails the header may be damaged: refuse further
        // frames rather than build on it.
        self.broken = true;
        write_at(&self.file, 0, &header.to_bytes())?;
        self.file.sync_data()?;
        self.broken = false;
        self.header = header;
        self.names_dirty = false;
        self.entries = total;
        self.frames += 1;
        self.region = Some(region);
        self.end = pos.max(self.end);
        Ok(())
    }
}

/// The chunks of a frame being written: where the next one goes and the entries so far.
struct Sink {
    frame: u64,
    pos: u64,
    pending: Vec<Entry>,
}

impl Sink {
    /// Appends `buf` (the file cursor is at `self.pos`) as chunk `name` and clears it.
    fn put(&mut self, w: &mut GsdWriter, buf: &mut Vec<u8>, name: &str, type_id: u8, n: u64, m: u32) -> io::Result<()> {
        let id = w.name_id(name)?;
        self.pending.push(Entry { frame: self.frame, n, location: self.pos, m, id, type_id, flags: 0 });
        (&w.file).write_all(buf)?;
        self.pos += buf.len() as u64;
        buf.clear();
        Ok(())
    }
}

/// Writes `names` as an `N × M` array of NUL-padded bytes (M = longest name + 1) and returns
/// `(N, M)`.
fn name_array<'a>(buf: &mut Vec<u8>, names: impl Iterator<Item = &'a str> + Clone) -> (u64, u32) {
    let m = names.clone().map(str::len).max().unwrap_or(0) + 1;
    let mut rows = 0;
    for s in names {
        buf.extend_from_slice(s.as_bytes());
        buf.resize(buf.len() + m - s.len(), 0);
        rows += 1;
    }
    (rows, m as u32)
}

/// The position of a particle in HOOMD's box `[−L/2, L/2)` (in f32) and the image counts that
/// keep `position + image·a` equal to the engine's unwrapped position minus L/2, with the box
/// vectors a of the tilt xz = `offset`/Lz (a change of the z image moves x by the offset).
fn hoomd_position(r: [f64; 3], image: [i32; 3], l: [f64; 3], lf: [f32; 3], offset: f64) -> ([f32; 3], [i32; 3]) {
    let mut out = [0f32; 3];
    let mut img = image;
    let mut r = r;
    for k in [2, 0, 1] {
        let mut x = r[k] - 0.5 * l[k];
        let s = ((x + 0.5 * l[k]) / l[k]).floor();
        if s != 0.0 && s.is_finite() {
            x -= s * l[k];
            img[k] = img[k].saturating_add(s as i32);
            if k == 2 {
                r[0] -= s * offset;
            }
        }
        // Rounding to f32 may land exactly on +L/2, which HOOMD does not accept.
        let half = 0.5 * lf[k];
        let mut xf = x as f32;
        if xf >= half {
            xf -= lf[k];
            img[k] = img[k].saturating_add(1);
            if k == 2 {
                r[0] -= offset;
            }
        } else if xf < -half {
            xf += lf[k];
            img[k] = img[k].saturating_sub(1);
            if k == 2 {
                r[0] += offset;
            }
        }
        out[k] = xf;
    }
    (out, img)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_land_in_the_hoomd_box() {
        let l = [5.0, 7.0, 3.0];
        let lf = l.map(|x| x as f32);
        for x in [0.0, 1e-12, 2.5, 4.999_999_999_9, 5.0 - f64::EPSILON * 4.0, -0.1, 5.1, 12.3] {
            let r = [x, x, x];
            let (p, img) = hoomd_position(r, [2, -1, 0], l, lf, 0.0);
            for k in 0..3 {
                assert!(p[k] >= -0.5 * lf[k] && p[k] < 0.5 * lf[k], "{x} -> {p:?}");
                let unwrapped = p[k] as f64 + img[k] as f64 * l[k];
                let want = r[k] + [2, -1, 0][k] as f64 * l[k] - 0.5 * l[k];
                assert!((unwrapped - want).abs() < 1e-5, "{x}: {unwrapped} vs {want}");
            }
        }
    }

    #[test]
    fn namelist_is_padded_and_terminated() {
        let names: Vec<String> = CHUNK_NAMES.iter().map(|s| s.to_string()).collect();
        let b = namelist_bytes(&names);
        assert_eq!(b.len() % 64, 0);
        assert_eq!(*b.last().unwrap(), 0);
        let exact = vec!["x".repeat(62)];
        assert_eq!(namelist_bytes(&exact).len(), 64);
        let full = vec!["x".repeat(63)];
        assert_eq!(namelist_bytes(&full).len(), 128);
    }
}
