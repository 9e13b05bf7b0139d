//! `.npy` headers from untrusted files: odd but valid ones are read, hostile ones are errors.
mod common;
use common::*;
use demos::read_npz;

/// The small set's npz with the `states` entry's header text (and version) replaced.
fn with_states_header(version: u8, header: &str, data_len: Option<usize>) -> Result<usize, String> {
    let (trajs, spec) = small_set();
    let arrays = raw_arrays(&trajs);
    let mut entries: Vec<(String, Vec<u8>)> = arrays
        .iter()
        .map(|a| (format!("{}.npy", a.name), a.npy()))
        .collect();
    let data = &arrays[0].data;
    let mut npy = b"\x93NUMPY".to_vec();
    npy.push(version);
    npy.push(0);
    if version == 1 {
        npy.extend_from_slice(&(header.len() as u16).to_le_bytes());
    } else {
        npy.extend_from_slice(&(header.len() as u32).to_le_bytes());
    }
    npy.extend_from_slice(header.as_bytes());
    npy.extend_from_slice(&data[..data_len.unwrap_or(data.len()).min(data.len())]);
    entries[0].1 = npy;
    let tmp = scratch("npy");
    let p = tmp.path().join("h.npz");
    write_entries(&p, &entries);
    read_npz(&p, &spec)
        .map(|t| t.len())
        .map_err(|e| e.to_string())
}

#[test]
fn valid_variants_are_read() {
    let plain = "{'descr': '<f4', 'fortran_order': False, 'shape': (11, 5), }\n";
    assert_eq!(with_states_header(1, plain, None), Ok(3));
    assert_eq!(with_states_header(2, plain, None), Ok(3));
    assert_eq!(with_states_header(3, plain, None), Ok(3));
    // other key order, double quotes, no trailing comma, extra spaces
    let odd = "{ \"shape\" : ( 11 , 5 ) , 'fortran_order':False,'descr':\"<f4\"}   \n";
    assert_eq!(with_states_header(1, odd, None), Ok(3));
}

#[test]
fn hostile_headers_are_errors_naming_the_array() {
    let cases = [
        (
            1,
            "{'descr': '<f4', 'fortran_order': False, 'shape': (99999999999999999999, 5), }",
            "dimension too large",
        ),
        (
            1,
            "{'descr': '<f4', 'fortran_order': False, 'shape': (4294967296, 4294967296), }",
            "is too large",
        ),
        (
            1,
            "{'descr': '<f4', 'fortran_order': False, }",
            "header has no 'shape'",
        ),
        (
            1,
            "{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (11, 5), }",
            "structured dtypes are not supported",
        ),
        (
            1,
            "{'descr': '<f4', 'fortran_order': 0, 'shape': (11, 5), }",
            "expected True or False",
        ),
        (
            1,
            "{'descr': '<f4', 'fortran_order': False, 'shape': (11, 5), 'x': 1}",
            "unexpected header key 'x'",
        ),
        (
            1,
            "{'descr': '<f4', 'fortran_order': False, 'shape': (11, 5), } junk",
            "trailing characters",
        ),
        (
            1,
            "{'descr': '<f4', 'fortran_order': False, 'shape': (11, -5), }",
            "expected a dimension",
        ),
        (1, "{'descr': '<f4", "unterminated string"),
        (
            1,
            "{'descr': 'f4', 'fortran_order': False, 'shape': (11, 5), }",
            "dtype f4 is not float32",
        ),
        (
            1,
            "{'descr': '<u8', 'fortran_order': False, 'shape': (11, 5), }",
            "dtype <u8 is not float32",
        ),
        (
            7,
            "{'descr': '<f4', 'fortran_order': False, 'shape': (11, 5), }",
            "unsupported npy format version 7.0",
        ),
    ];
    for (v, h, msg) in cases {
        let e = with_states_header(v, h, None).unwrap_err();
        assert!(
            e.contains("h.npz: array `states`") && e.contains(msg),
            "{h:?}: {e}"
        );
    }
    // a header length far past the entry (v2 has a 32-bit length): no huge allocation, an error
    let (trajs, spec) = small_set();
    let mut entries: Vec<(String, Vec<u8>)> = raw_arrays(&trajs)
        .iter()
        .map(|a| (format!("{}.npy", a.name), a.npy()))
        .collect();
    let mut npy = b"\x93NUMPY\x02\x00".to_vec();
    npy.extend_from_slice(&u32::MAX.to_le_bytes());
    npy.extend_from_slice(b"{'descr': '<f4'}");
    entries[0].1 = npy;
    let tmp = scratch("npy-len");
    let p = tmp.path().join("h.npz");
    write_entries(&p, &entries);
    let e = read_npz(&p, &spec).unwrap_err().to_string();
    assert!(
        e.contains("header of 4294967295 bytes runs past the end of the entry"),
        "{e}"
    );
    // not npy at all
    entries[0].1 = b"hello".to_vec();
    write_entries(&p, &entries);
    let e = read_npz(&p, &spec).unwrap_err().to_string();
    assert!(e.contains("not an npy array"), "{e}");
}

#[test]
fn data_shorter_than_the_header_claims() {
    let plain = "{'descr': '<f4', 'fortran_order': False, 'shape': (11, 5), }\n";
    let e = with_states_header(1, plain, Some(100)).unwrap_err();
    assert!(
        e.contains("truncated: shape [11, 5] needs 220 bytes of data, the entry has 100"),
        "{e}"
    );
}
