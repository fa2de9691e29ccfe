-- The image store's size (`GET /api/v1/images`: the count and SUM(bytes) of `images`) read from
-- an index instead of the table. In each row `bytes` comes after the PNG, and a PNG larger than
-- a page lies in a chain of overflow pages that SQLite walks to reach any column after it:
-- summing `bytes` over the table read the whole store (measured: 10,000 frames of 1 MB, 10.6 GB
-- read, 1.8-3.8 s a request). The index holds `bytes` alone, so the sum reads a few pages.
CREATE INDEX images_bytes ON images (bytes);
