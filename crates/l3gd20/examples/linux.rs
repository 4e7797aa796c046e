//! Reads the FIFO of an L3GD20 on a Raspberry Pi's first SPI bus through
//! linux-embedded-hal and prints the yaw rate, once a second.
//!
//!     cargo run -p l3gd20 --example linux -- /dev/spidev0.0

use std::thread::sleep;
use std::time::Duration;

use l3gd20::{FIFO_DEPTH, L3gd20, Settings};
use linux_embedded_hal::SpidevDevice;
use linux_embedded_hal::spidev::{SpiModeFlags, SpidevOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "/dev/spidev0.0".into());
    let mut spi = SpidevDevice::open(&path)?;
    // The L3GD20 wants SPI mode 3 and at most 10 MHz.
    spi.configure(
        &SpidevOptions::new()
            .bits_per_word(8)
            .max_speed_hz(8_000_000)
            .mode(SpiModeFlags::SPI_MODE_3)
            .build(),
    )?;

    let mut gyro = L3gd20::new_with_spi(spi);
    let chip = gyro.probe()?;
    let settings = Settings::default();
    gyro.configure(&settings)?;
    println!("{chip} at {} Hz", chip.odr_hz(settings.odr));

    let dps_per_digit = settings.full_scale.sensitivity_dps();
    let mut samples = [[0i16; 3]; FIFO_DEPTH];
    loop {
        sleep(Duration::from_secs(1));
        let batch = gyro.read_fifo(&mut samples)?;
        if batch.overrun {
            println!("FIFO overrun: samples were lost");
        }
        let n = batch.count.max(1) as f64;
        let z: f64 = samples[..batch.count]
            .iter()
            .map(|s| f64::from(s[2]) * dps_per_digit)
            .sum();
        println!("{} samples, mean yaw rate {:.3} deg/s", batch.count, z / n);
    }
}
