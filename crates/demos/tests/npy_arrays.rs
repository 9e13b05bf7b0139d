//! The general npz arrays (`read_npz_arrays` / `write_npz_arrays`): what the oracle's float64
//! reference cases go through. Round trips at odd shapes, Fortran order in n-d, big-endian,
//! and the errors of a mismatched array or a bad bool byte.
mod common;
use common::*;
use demos::{NpyArray, Values, read_npz_arrays, write_npz_arrays};

fn arr(shape: &[usize], values: Values) -> NpyArray {
    NpyArray::new(shape.to_vec(), values).unwrap()
}

#[test]
fn every_dtype_and_odd_shapes_round_trip() {
    let f64s: Vec<f64> = (0..30).map(|i| (i as f64 - 7.5) / 3.0).collect();
    let arrays = vec![
        (
            "a/f32",
            arr(
                &[3, 5],
                Values::F32((0..15).map(|i| i as f32 * 0.1).collect()),
            ),
        ),
        ("f64_3d", arr(&[2, 3, 5], Values::F64(f64s))),
        ("scalar", arr(&[], Values::F64(vec![-0.125]))),
        ("empty", arr(&[0, 7], Values::F32(vec![]))),
        (
            "flags",
            arr(&[7], Values::Bool((0..7).map(|i| i % 3 == 0).collect())),
        ),
    ];
    let dir = scratch("arrays");
    let p = dir.path().join("a.npz");
    write_npz_arrays(&p, arrays.iter().map(|(k, a)| (*k, a))).unwrap();
    let back = read_npz_arrays(&p).unwrap();
    assert_eq!(back.len(), arrays.len());
    for (k, a) in &arrays {
        assert_eq!(back.get(*k), Some(a), "{k}");
    }
    assert!(!dir.path().join("a.npz.tmp").exists());
}

#[test]
fn fortran_order_in_three_dimensions_is_reordered_to_c() {
    let (d0, d1, d2) = (2, 3, 4);
    let c_order: Vec<f64> = (0..d0 * d1 * d2).map(|i| i as f64).collect();
    // Column-major: the first index runs fastest.
    let mut col_major = Vec::new();
    for k in 0..d2 {
        for j in 0..d1 {
            for i in 0..d0 {
                col_major.push(c_order[(i * d1 + j) * d2 + k]);
            }
        }
    }
    let mut raw = RawArray::f8("x", vec![d0, d1, d2], &col_major);
    raw.fortran = true;
    let mut big = RawArray::f8("big", vec![2, 2], &[]);
    big.descr = ">f8";
    big.data = [1.5f64, -2.0, 3.25, 1e300]
        .iter()
        .flat_map(|v| v.to_be_bytes())
        .collect();
    let dir = scratch("fortran3");
    let p = dir.path().join("f.npz");
    write_raw_npz(&p, &[raw, big], false);
    let back = read_npz_arrays(&p).unwrap();
    assert_eq!(back["x"], arr(&[d0, d1, d2], Values::F64(c_order)));
    assert_eq!(
        back["big"],
        arr(&[2, 2], Values::F64(vec![1.5, -2.0, 3.25, 1e300]))
    );
}

#[test]
fn an_array_must_fill_its_shape() {
    let e = NpyArray::new(vec![2, 3], Values::F32(vec![0.0; 5])).unwrap_err();
    assert!(e.contains("shape [2, 3] holds 6 values, 5 given"), "{e}");
    let e = NpyArray::new(vec![usize::MAX, 2], Values::F32(vec![])).unwrap_err();
    assert!(e.contains("is too large"), "{e}");
}

#[test]
fn a_bool_byte_other_than_0_or_1_names_the_array() {
    let mut raw = RawArray::f4("flags", vec![3], &[]);
    raw.descr = "|b1";
    raw.data = vec![1, 0, 2];
    let dir = scratch("badbool");
    let p = dir.path().join("b.npz");
    write_raw_npz(&p, &[raw], true);
    let e = read_npz_arrays(&p).unwrap_err().to_string();
    assert!(e.contains("b.npz"), "{e}");
    assert!(
        e.contains("array `flags`") && e.contains("bool element 2 is the byte 2, not 0 or 1"),
        "{e}"
    );
}
