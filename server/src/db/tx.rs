//! An open transaction of either engine, for code that runs the same statements on both: each
//! statement is written once in [`on_tx!`] and type-checked for both engines, and where they
//! differ (PostgreSQL's advisory locks between server processes) the caller matches on [`Tx`].

/// An open transaction of either engine, borrowed.
pub(crate) enum Tx<'a, 't> {
    Sqlite(&'a mut sqlx::Transaction<'t, sqlx::Sqlite>),
    Postgres(&'a mut sqlx::Transaction<'t, sqlx::Postgres>),
}

impl Tx<'_, '_> {
    pub(crate) fn is_postgres(&self) -> bool {
        matches!(self, Tx::Postgres(_))
    }
}

/// Runs `$body` with `$c` bound to the connection of the transaction `$tx` (a `&mut Tx`),
/// whichever engine it is: the statement is written once and type-checked for both.
macro_rules! on_tx {
    ($tx:expr, $c:ident => $body:expr) => {
        match $tx {
            $crate::db::tx::Tx::Sqlite(t) => {
                let $c = &mut ***t;
                $body
            }
            $crate::db::tx::Tx::Postgres(t) => {
                let $c = &mut ***t;
                $body
            }
        }
    };
}
pub(crate) use on_tx;
