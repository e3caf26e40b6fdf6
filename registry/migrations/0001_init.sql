-- tland registry on PostgreSQL, schema 1 (the same tables as the SQLite store's schema 2).
-- Applied by registry/pg.py inside one transaction under an advisory lock; never edit a
-- migration that has shipped, add 0002_*.sql instead.

CREATE TABLE pads (
    pad_id           text PRIMARY KEY,
    info_json        text NOT NULL,
    last_status_json text,
    online           boolean NOT NULL DEFAULT false,
    first_seen_s     double precision NOT NULL,
    last_seen_s      double precision NOT NULL,
    lat_deg          double precision NOT NULL,
    lon_deg          double precision NOT NULL,
    ready            boolean NOT NULL DEFAULT false,  -- the last status says READY
    status_rx_s      double precision,                -- when a registry received it (Unix s)
    status_epoch     text,                            -- its signed boot epoch and seq
    status_seq       bigint
);
-- "ready near a point": bounding-box prefilter on the ready, online pads only
CREATE INDEX pads_ready_near ON pads (lat_deg, lon_deg) WHERE ready AND online;

CREATE TABLE history (
    id       bigint GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
    pad_id   text NOT NULL,
    stamp_s  double precision NOT NULL,
    state    text NOT NULL,
    ready    boolean NOT NULL,
    online   boolean NOT NULL DEFAULT true,
    epoch    text,    -- the (epoch, seq) of the status the sample was made from
    seq      bigint
);
-- one pad's history by time; retention by time; one row per status however many replicas saw it
CREATE INDEX history_pad_stamp ON history (pad_id, stamp_s);
CREATE INDEX history_stamp ON history (stamp_s);
CREATE UNIQUE INDEX history_status ON history (pad_id, epoch, seq, online);
