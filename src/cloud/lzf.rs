//! LZF decompression (liblzf's format), as PCL's `binary_compressed` PCD files use. Bounds-checked: corrupt input
//! is an error, never a panic or an out-of-bounds read.

/// Decompresses `input` into exactly `expected_len` bytes.
pub fn decompress(input: &[u8], expected_len: usize) -> Result<Vec<u8>, crate::error::FormatError> {
    decompress_message(input, expected_len).map_err(crate::error::FormatError)
}

fn decompress_message(input: &[u8], expected_len: usize) -> Result<Vec<u8>, String> {
    // LZF expands at most ~88× (a 3-byte back reference yields 264 bytes): never trust a header's size more than that.
    let mut out = Vec::with_capacity(expected_len.min(input.len().saturating_mul(90).saturating_add(64)));
    let mut ip = 0;
    while ip < input.len() {
        let ctrl = input[ip] as usize;
        ip += 1;
        if ctrl < 32 {
            // Literal run of ctrl + 1 bytes.
            let n = ctrl + 1;
            if ip + n > input.len() {
                return Err("LZF literal run past the end of the compressed data".into());
            }
            if out.len() + n > expected_len {
                return Err("LZF data decompresses to more bytes than the header says".into());
            }
            out.extend_from_slice(&input[ip..ip + n]);
            ip += n;
        } else {
            // Back reference: length (ctrl >> 5) + 2, offset from the low 5 bits and the next byte.
            let mut len = ctrl >> 5;
            if len == 7 {
                let extra = *input.get(ip).ok_or("LZF back reference truncated")?;
                len += extra as usize;
                ip += 1;
            }
            let low = *input.get(ip).ok_or("LZF back reference truncated")? as usize;
            ip += 1;
            let back = ((ctrl & 0x1f) << 8) + low + 1;
            if back > out.len() {
                return Err("LZF back reference before the start of the output".into());
            }
            let n = len + 2;
            if out.len() + n > expected_len {
                return Err("LZF data decompresses to more bytes than the header says".into());
            }
            let start = out.len() - back;
            for k in 0..n {
                let b = out[start + k];
                out.push(b);
            }
        }
    }
    if out.len() != expected_len {
        return Err(format!("LZF data decompresses to {} bytes, the header says {expected_len}", out.len()));
    }
    Ok(out)
}

/// Compresses with literal runs only (valid LZF that every decoder reads): for writing test files.
pub fn compress_literal(input: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(input.len() + input.len() / 32 + 1);
    for chunk in input.chunks(32) {
        out.push((chunk.len() - 1) as u8);
        out.extend_from_slice(chunk);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn literals_and_back_references_decode() {
        let data: Vec<u8> = (0..200u8).collect();
        assert_eq!(decompress(&compress_literal(&data), 200).unwrap(), data);
        // "abcabcabc": literal "abc" then a back reference of length 6 at distance 3 (ctrl = (4 << 5) | 0, off 2).
        let enc = [2u8, b'a', b'b', b'c', 4 << 5, 2];
        assert_eq!(decompress(&enc, 9).unwrap(), b"abcabcabc");
    }

    #[test]
    fn corrupt_input_is_an_error() {
        assert!(decompress(&[5, 1, 2], 6).is_err());
        assert!(decompress(&[1 << 5, 9], 3).is_err());
        assert!(decompress(&[0, 1], 5).is_err());
        assert!(decompress(&[0, 1, 0, 2], 1).is_err());
        assert!(decompress(&[7 << 5], 10).is_err());
    }
}
