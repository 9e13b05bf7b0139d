//! `.npy` arrays: a strict header parser for untrusted input (format versions 1–3), the
//! decoder and the writer. Every length is checked against the bytes actually present before
//! anything is allocated, and shape products are overflow-checked. Only plain arrays are
//! accepted: a header dict with `descr` (float32, float64 or bool, either byte order),
//! `fortran_order` and `shape`. This is the project's one npy reader: the demonstration files
//! and the float64 reference cases of `sparsedice-core`'s oracle both go through it.

/// An array's values in C (row-major) order.
#[derive(Clone, Debug, PartialEq)]
pub enum Values {
    F32(Vec<f32>),
    F64(Vec<f64>),
    Bool(Vec<bool>),
}

impl Values {
    /// The number of elements.
    pub fn len(&self) -> usize {
        match self {
            Values::F32(v) => v.len(),
            Values::F64(v) => v.len(),
            Values::Bool(v) => v.len(),
        }
    }

    /// Whether there are no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Bytes per element in a file.
    fn width(&self) -> usize {
        match self {
            Values::F32(_) => 4,
            Values::F64(_) => 8,
            Values::Bool(_) => 1,
        }
    }

    /// The numpy dtype string of these values as this crate writes them.
    pub fn descr(&self) -> &'static str {
        match self {
            Values::F32(_) => "<f4",
            Values::F64(_) => "<f8",
            Values::Bool(_) => "|b1",
        }
    }
}

/// One array: a shape and exactly as many values, in C order (a Fortran-order file is
/// reordered when read). Built only through [`NpyArray::new`], so the two always agree.
#[derive(Clone, Debug, PartialEq)]
pub struct NpyArray {
    shape: Vec<usize>,
    values: Values,
}

impl NpyArray {
    /// An array of `shape` (empty for a scalar); an error when the values do not fill it.
    pub fn new(shape: Vec<usize>, values: Values) -> Result<Self, String> {
        let count = element_count(&shape)?;
        if count != values.len() {
            return Err(format!(
                "shape {shape:?} holds {count} values, {} given",
                values.len()
            ));
        }
        Ok(Self { shape, values })
    }

    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    pub fn values(&self) -> &Values {
        &self.values
    }

    pub fn into_parts(self) -> (Vec<usize>, Values) {
        (self.shape, self.values)
    }
}

/// Decodes a whole `.npy` entry: the header, then exactly shape-product elements (a short or
/// long data section is an error), reordered to C order.
pub(crate) fn decode(bytes: &[u8]) -> Result<NpyArray, String> {
    let header = parse_header(bytes)?;
    let rest = &bytes[header.data_offset..];
    let not_float = || format!("dtype {} is not float32 or float64", header.descr);
    let little = match header.descr.chars().next() {
        Some('<' | '|' | '=') => true,
        Some('>') => false,
        _ => return Err(not_float()),
    };
    let width = match header.descr.get(1..) {
        Some("f4") => 4,
        Some("f8") => 8,
        Some("b1") => 1,
        _ => return Err(not_float()),
    };
    let shape = header.shape;
    let need = element_count(&shape)?
        .checked_mul(width)
        .ok_or_else(|| format!("shape {shape:?} is too large"))?;
    if rest.len() < need {
        return Err(format!(
            "truncated: shape {shape:?} needs {need} bytes of data, the entry has {}",
            rest.len()
        ));
    }
    if rest.len() > need {
        return Err(format!(
            "shape {shape:?} needs {need} bytes of data, the entry has {} (trailing bytes)",
            rest.len()
        ));
    }
    let mut values = match width {
        4 => Values::F32(
            rest.chunks_exact(4)
                .map(|c| {
                    let b = [c[0], c[1], c[2], c[3]];
                    if little {
                        f32::from_le_bytes(b)
                    } else {
                        f32::from_be_bytes(b)
                    }
                })
                .collect(),
        ),
        8 => Values::F64(
            rest.chunks_exact(8)
                .map(|c| {
                    let b = [c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]];
                    if little {
                        f64::from_le_bytes(b)
                    } else {
                        f64::from_be_bytes(b)
                    }
                })
                .collect(),
        ),
        _ => Values::Bool(
            rest.iter()
                .enumerate()
                .map(|(i, &b)| match b {
                    0 => Ok(false),
                    1 => Ok(true),
                    _ => Err(format!("bool element {i} is the byte {b}, not 0 or 1")),
                })
                .collect::<Result<_, _>>()?,
        ),
    };
    if header.fortran && shape.len() > 1 {
        values = match values {
            Values::F32(v) => Values::F32(fortran_to_c(&v, &shape)),
            Values::F64(v) => Values::F64(fortran_to_c(&v, &shape)),
            Values::Bool(v) => Values::Bool(fortran_to_c(&v, &shape)),
        };
    }
    Ok(NpyArray { shape, values })
}

/// An `.npy` v1.0 file: magic, header dict padded so the data starts at a multiple of 64
/// (version 2.0 when the dict does not fit v1's u16 length), little-endian data.
pub(crate) fn encode(a: &NpyArray) -> Vec<u8> {
    let dims = match &a.shape[..] {
        [n] => format!("({n},)"),
        shape => format!(
            "({})",
            shape
                .iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut header = format!(
        "{{'descr': '{}', 'fortran_order': False, 'shape': {dims}, }}",
        a.values.descr()
    );
    // v1's u16 length must hold the dict after up to 64 bytes of padding.
    let v1 = 10 + header.len() + 64 <= usize::from(u16::MAX);
    let prefix = if v1 { 10 } else { 12 };
    let unpadded = prefix + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(prefix + header.len() + a.values.width() * a.values.len());
    out.extend_from_slice(b"\x93NUMPY");
    if v1 {
        out.extend_from_slice(&[1, 0]);
        out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    } else {
        out.extend_from_slice(&[2, 0]);
        out.extend_from_slice(&(header.len() as u32).to_le_bytes());
    }
    out.extend_from_slice(header.as_bytes());
    match &a.values {
        Values::F32(v) => v
            .iter()
            .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
        Values::F64(v) => v
            .iter()
            .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
        Values::Bool(v) => out.extend(v.iter().map(|&b| u8::from(b))),
    }
    out
}

/// The product of the dimensions, overflow-checked (1 for a scalar).
fn element_count(shape: &[usize]) -> Result<usize, String> {
    shape
        .iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| format!("shape {shape:?} is too large"))
}

/// Reorders column-major (first index fastest) data into row-major.
fn fortran_to_c<T: Copy>(raw: &[T], shape: &[usize]) -> Vec<T> {
    let mut out = raw.to_vec();
    let mut idx = vec![0usize; shape.len()];
    for &x in raw {
        // `idx` walks the array in Fortran order; place each element at its C offset.
        let off = idx.iter().zip(shape).fold(0, |off, (&i, &d)| off * d + i);
        out[off] = x;
        for (i, &d) in idx.iter_mut().zip(shape) {
            *i += 1;
            if *i < d {
                break;
            }
            *i = 0;
        }
    }
    out
}

/// A parsed header and the offset of the data that follows it.
#[derive(Debug, PartialEq, Eq)]
struct Header {
    descr: String,
    fortran: bool,
    shape: Vec<usize>,
    data_offset: usize,
}

fn parse_header(bytes: &[u8]) -> Result<Header, String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("not an npy array (magic \\x93NUMPY missing)".into());
    }
    let (len, start): (usize, usize) = match bytes[6] {
        1 => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10),
        2 | 3 if bytes.len() >= 12 => {
            let l = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
            (
                usize::try_from(l).map_err(|_| "header too long".to_string())?,
                12,
            )
        }
        v => return Err(format!("unsupported npy format version {v}.{}", bytes[7])),
    };
    let end = start
        .checked_add(len)
        .filter(|&e| e <= bytes.len())
        .ok_or_else(|| format!("header of {len} bytes runs past the end of the entry"))?;
    let text =
        std::str::from_utf8(&bytes[start..end]).map_err(|_| "header is not UTF-8".to_string())?;
    let mut p = Parser {
        s: text.trim_end(),
        i: 0,
    };
    let (mut descr, mut fortran, mut shape) = (None, None, None);
    p.expect('{')?;
    loop {
        p.ws();
        if p.eat('}') {
            break;
        }
        let key = p.string()?;
        p.expect(':')?;
        match key.as_str() {
            "descr" => {
                descr = Some(
                    p.string()
                        .map_err(|e| format!("descr: {e} (structured dtypes are not supported)"))?,
                )
            }
            "fortran_order" => fortran = Some(p.boolean()?),
            "shape" => shape = Some(p.tuple()?),
            other => return Err(format!("unexpected header key '{other}'")),
        }
        p.ws();
        if !p.eat(',') {
            p.expect('}')?;
            break;
        }
    }
    p.ws();
    if p.i != p.s.len() {
        return Err("trailing characters after the header dict".into());
    }
    Ok(Header {
        descr: descr.ok_or("header has no 'descr'")?,
        fortran: fortran.ok_or("header has no 'fortran_order'")?,
        shape: shape.ok_or("header has no 'shape'")?,
        data_offset: end,
    })
}

struct Parser<'a> {
    s: &'a str,
    i: usize,
}

impl Parser<'_> {
    fn ws(&mut self) {
        while self.s[self.i..].starts_with([' ', '\t', '\n', '\r']) {
            self.i += 1;
        }
    }
    fn eat(&mut self, c: char) -> bool {
        if self.s[self.i..].starts_with(c) {
            self.i += c.len_utf8();
            true
        } else {
            false
        }
    }
    fn expect(&mut self, c: char) -> Result<(), String> {
        self.ws();
        if self.eat(c) {
            Ok(())
        } else {
            Err(format!(
                "bad header: expected '{c}' at character {}",
                self.i
            ))
        }
    }
    fn string(&mut self) -> Result<String, String> {
        self.ws();
        let q = match self.s[self.i..].chars().next() {
            Some(q @ ('\'' | '"')) => q,
            _ => {
                return Err(format!(
                    "bad header: expected a string at character {}",
                    self.i
                ));
            }
        };
        let rest = &self.s[self.i + 1..];
        let close = rest.find(q).ok_or("bad header: unterminated string")?;
        self.i += close + 2;
        Ok(rest[..close].to_string())
    }
    fn boolean(&mut self) -> Result<bool, String> {
        self.ws();
        for (word, v) in [("True", true), ("False", false)] {
            if self.s[self.i..].starts_with(word) {
                self.i += word.len();
                return Ok(v);
            }
        }
        Err(format!(
            "bad header: expected True or False at character {}",
            self.i
        ))
    }
    fn tuple(&mut self) -> Result<Vec<usize>, String> {
        self.expect('(')?;
        let mut dims = Vec::new();
        loop {
            self.ws();
            if self.eat(')') {
                return Ok(dims);
            }
            let digits = self.s[self.i..]
                .bytes()
                .take_while(u8::is_ascii_digit)
                .count();
            if digits == 0 {
                return Err(format!(
                    "bad header: expected a dimension at character {}",
                    self.i
                ));
            }
            let d = self.s[self.i..self.i + digits]
                .parse()
                .map_err(|_| "bad header: dimension too large".to_string())?;
            self.i += digits;
            dims.push(d);
            self.ws();
            if !self.eat(',') {
                self.expect(')')?;
                return Ok(dims);
            }
        }
    }
}
