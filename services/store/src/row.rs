//! Reading one row: a column decoded, JSON and enum names in TEXT columns; and the write
//! transaction every statement runs in.

use super::{StoreError, StoreResult};
use sqlx::Row as _;
use sqlx::any::AnyRow;

/// A write transaction.
pub(crate) type Tx = sqlx::Transaction<'static, sqlx::Any>;

/// Reads a column, with sqlx's error when it does not decode.
pub(crate) fn get<T>(row: &AnyRow, col: &str) -> StoreResult<T>
where
    T: for<'r> sqlx::Decode<'r, sqlx::Any> + sqlx::Type<sqlx::Any>,
{
    Ok(row.try_get::<T, _>(col)?)
}

/// A TEXT column holding JSON.
pub(crate) fn json(row: &AnyRow, col: &str) -> StoreResult<serde_json::Value> {
    let text: String = get(row, col)?;
    serde_json::from_str(&text).map_err(|_| StoreError::Corrupt(text))
}

/// A nullable TEXT column holding JSON.
pub(crate) fn json_opt(row: &AnyRow, col: &str) -> StoreResult<Option<serde_json::Value>> {
    match get::<Option<String>>(row, col)? {
        None => Ok(None),
        Some(t) => Ok(Some(
            serde_json::from_str(&t).map_err(|_| StoreError::Corrupt(t))?,
        )),
    }
}

/// A TEXT column holding one of an enum's names.
pub(crate) fn parsed<T>(
    row: &AnyRow,
    col: &str,
    parse: impl Fn(&str) -> Option<T>,
) -> StoreResult<T> {
    let text: String = get(row, col)?;
    parse(&text).ok_or(StoreError::Corrupt(text))
}
