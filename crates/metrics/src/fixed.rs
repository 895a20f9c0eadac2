//! The schema's fixed-size arrays (`start.pose`, `control.waypoints`' points), read with their
//! length checked, in one place for every reader (TOML files, the console's JSON, Python
//! dicts).
//!
//! serde's own `[T; N]` reads `N` elements and stops: whether elements are left over is the
//! format's to check. serde_json checks (it refuses the rest of the array), toml does not, so a
//! scenario file with `pose = [0, 0, 0, 99]` (or 100,000 numbers) passed where the same JSON
//! was refused. These readers count the whole array and refuse any other length, naming the
//! length expected; the reader's message adds the key.

use std::fmt;
use std::marker::PhantomData;

use serde::de::{Deserialize, Deserializer, Error, IgnoredAny, SeqAccess, Visitor};

/// An array of exactly `N` elements.
struct Exact<T, const N: usize>([T; N]);

struct ExactVisitor<T, const N: usize>(PhantomData<T>);

impl<'de, T: Deserialize<'de>, const N: usize> Visitor<'de> for ExactVisitor<T, N> {
    type Value = [T; N];

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "an array of exactly {N} numbers")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[T; N], A::Error> {
        let mut out = Vec::with_capacity(N);
        while out.len() < N {
            match seq.next_element()? {
                Some(x) => out.push(x),
                None => return Err(A::Error::invalid_length(out.len(), &self)),
            }
        }
        let mut len = N;
        while seq.next_element::<IgnoredAny>()?.is_some() {
            len = len.saturating_add(1);
        }
        if len != N {
            return Err(A::Error::invalid_length(len, &self));
        }
        let n = out.len();
        out.try_into()
            .map_err(|_| A::Error::invalid_length(n, &self))
    }
}

impl<'de, T: Deserialize<'de>, const N: usize> Deserialize<'de> for Exact<T, N> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_seq(ExactVisitor::<T, N>(PhantomData))
            .map(Exact)
    }
}

/// `#[serde(deserialize_with = "crate::fixed::array")]` for a `[T; N]` field.
pub(crate) fn array<'de, D, T, const N: usize>(d: D) -> Result<[T; N], D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    Exact::<T, N>::deserialize(d).map(|e| e.0)
}

/// `#[serde(deserialize_with = "crate::fixed::vec_of_arrays")]` for a `Vec<[T; N]>` field.
pub(crate) fn vec_of_arrays<'de, D, T, const N: usize>(d: D) -> Result<Vec<[T; N]>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    Vec::<Exact<T, N>>::deserialize(d).map(|v| v.into_iter().map(|e| e.0).collect())
}
