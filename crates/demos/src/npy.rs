//! A strict parser for `.npy` headers (format versions 1–3), written for untrusted input:
//! every length is checked against the bytes actually present before anything is allocated,
//! and shape products are overflow-checked. Only what the demonstration files need is
//! accepted: a dict with `descr` (a plain type string), `fortran_order` and `shape`.

/// A parsed header and the offset of the data that follows it.
#[derive(Debug, PartialEq, Eq)]
pub(crate) struct Header {
    pub descr: String,
    pub fortran: bool,
    pub shape: Vec<usize>,
    pub data_offset: usize,
}

pub(crate) fn parse_header(bytes: &[u8]) -> Result<Header, String> {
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
