//! What every table of records shares: an explicit column list, the mapping of a row onto its
//! record, and the three statements written once for all of them: get by key, list a page, and
//! create under an Idempotency-Key. The resource modules say only what differs.

use super::idempotency::{IdempotencyRecord, IdempotencyWrite, idempotency_in, keep_key};
pub(crate) use super::row::{Tx, get, json, json_opt, parsed};
use super::{Store, StoreResult};
use sqlx::any::AnyRow;

/// A record kept in one table.
pub(crate) trait Record: Sized + Send + Unpin {
    /// What the record is called in messages and in an idempotent create's stored answer
    /// (`{"<what>_id": ...}`).
    const WHAT: &'static str;
    const TABLE: &'static str;
    /// Every column the record reads, in the order SELECT and RETURNING name them.
    const COLUMNS: &'static str;
    fn from_row(row: &AnyRow) -> StoreResult<Self>;
}

/// A record whose key is a number the database hands out.
pub(crate) trait Numbered: Record {
    fn id(&self) -> i64;
}

/// Which part of a list: ordered by id, from after (oldest first) or before (newest first) a
/// cursor, at most `limit` records.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Page {
    pub newest_first: bool,
    /// The last id of the previous page.
    pub cursor: Option<i64>,
    pub limit: Option<i64>,
}

impl Page {
    /// Everything, oldest first.
    pub const ALL: Page = Page {
        newest_first: false,
        cursor: None,
        limit: None,
    };

    /// `limit` records, newest first, older than `before` when given.
    pub fn newest(before: Option<i64>, limit: i64) -> Page {
        Page {
            newest_first: true,
            cursor: before,
            limit: Some(limit),
        }
    }
}

/// `SELECT <columns> FROM <table>`, for the resource modules' own conditions.
pub(crate) fn select<R: Record>() -> String {
    format!("SELECT {} FROM {}", R::COLUMNS, R::TABLE)
}

/// A value bound to a `$n` placeholder.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Arg {
    Int(i64),
    Text(String),
}

impl From<i64> for Arg {
    fn from(v: i64) -> Arg {
        Arg::Int(v)
    }
}

impl From<&str> for Arg {
    fn from(v: &str) -> Arg {
        Arg::Text(v.to_string())
    }
}

type AnyQuery<'q> = sqlx::query::Query<'q, sqlx::Any, sqlx::any::AnyArguments<'q>>;

fn bind_all<'q>(mut q: AnyQuery<'q>, args: &[Arg]) -> AnyQuery<'q> {
    for a in args {
        q = match a {
            Arg::Int(v) => q.bind(*v),
            Arg::Text(v) => q.bind(v.clone()),
        };
    }
    q
}

impl Store {
    /// The record with this key (`id`), if there is one.
    pub(crate) async fn get_record<R: Record>(&self, id: impl Into<Arg>) -> StoreResult<Option<R>> {
        self.find_one("id = $1", &[id.into()]).await
    }

    /// The first record where `condition` (a WHERE clause with `$n` placeholders for `args`) holds.
    pub(crate) async fn find_one<R: Record>(
        &self,
        condition: &str,
        args: &[Arg],
    ) -> StoreResult<Option<R>> {
        let sql = format!("{} WHERE {condition}", select::<R>());
        bind_all(sqlx::query(&sql), args)
            .fetch_optional(&self.reader)
            .await?
            .map(|r| R::from_row(&r))
            .transpose()
    }

    /// Every record where `condition` holds; the condition may end in ORDER BY and LIMIT.
    pub(crate) async fn find_all<R: Record>(
        &self,
        condition: &str,
        args: &[Arg],
    ) -> StoreResult<Vec<R>> {
        let sql = format!("{} WHERE {condition}", select::<R>());
        bind_all(sqlx::query(&sql), args)
            .fetch_all(&self.reader)
            .await?
            .iter()
            .map(R::from_row)
            .collect()
    }

    /// A page of records, optionally only those whose `column` equals `value`.
    pub(crate) async fn list_records<R: Record>(
        &self,
        filter: Option<(&str, &str)>,
        page: Page,
    ) -> StoreResult<Vec<R>> {
        let mut conditions = vec!["1 = 1".to_string()];
        let mut args = Vec::new();
        if let Some((column, value)) = filter {
            args.push(Arg::from(value));
            conditions.push(format!("{column} = ${}", args.len()));
        }
        if let Some(c) = page.cursor {
            args.push(Arg::Int(c));
            let op = if page.newest_first { "<" } else { ">" };
            conditions.push(format!("id {op} ${}", args.len()));
        }
        let mut condition = conditions.join(" AND ");
        condition.push_str(if page.newest_first {
            " ORDER BY id DESC"
        } else {
            " ORDER BY id"
        });
        if let Some(l) = page.limit {
            args.push(Arg::Int(l));
            condition.push_str(&format!(" LIMIT ${}", args.len()));
        }
        self.find_all(&condition, &args).await
    }

    /// Opens the write transaction of a create. With an Idempotency-Key that was used before,
    /// nothing is to be written: the first request's answer comes back as `Err`.
    pub(crate) async fn begin_create(
        &self,
        idempotency: Option<&IdempotencyWrite>,
    ) -> StoreResult<Result<Tx, IdempotencyRecord>> {
        let mut tx = self.write().await?;
        if let Some(k) = idempotency
            && let Some(found) = idempotency_in(&mut tx, k.token_id, &k.key).await?
        {
            return Ok(Err(found));
        }
        Ok(Ok(tx))
    }
}

/// Commits a create begun with [`Store::begin_create`], keeping its Idempotency-Key (if any)
/// with the new record's id in the same transaction.
pub(crate) async fn commit_create<R: Numbered>(
    mut tx: Tx,
    idempotency: Option<&IdempotencyWrite>,
    record: &R,
) -> StoreResult<()> {
    if let Some(k) = idempotency {
        let mut answer = serde_json::Map::new();
        answer.insert(format!("{}_id", R::WHAT), record.id().into());
        keep_key(&mut tx, k, &answer.into()).await?;
    }
    tx.commit().await?;
    Ok(())
}
